//! RFC 6901 JSON Pointers: parse, and set a member whose parent exists.
//! (serde_json's `Value::pointer_mut` only reaches existing members; an axis may add one.)

use serde_json::Value;

/// The reference tokens of `pointer` (`~1` → `/`, `~0` → `~`). The empty pointer (the whole
/// request) cannot be swept.
pub fn parse(pointer: &str) -> Result<Vec<String>, String> {
    let Some(rest) = pointer.strip_prefix('/') else {
        return Err(format!(
            "`{pointer}` is not a JSON Pointer (RFC 6901): it starts with `/`, e.g. `/trajectory/gyration/omega`"
        ));
    };
    rest.split('/')
        .map(|token| {
            let mut out = String::with_capacity(token.len());
            let mut chars = token.chars();
            while let Some(c) = chars.next() {
                if c != '~' {
                    out.push(c);
                    continue;
                }
                match chars.next() {
                    Some('0') => out.push('~'),
                    Some('1') => out.push('/'),
                    _ => return Err(format!("`{pointer}`: `~` must be followed by 0 or 1 (RFC 6901)")),
                }
            }
            Ok(out)
        })
        .collect()
}

/// Set the member `tokens` names to `value`: the parent must exist (an object gains the member
/// if absent; an array's element must exist).
pub fn set(doc: &mut Value, tokens: &[String], value: Value) -> Result<(), String> {
    check_parent(doc, tokens)?;
    let Some((last, parents)) = tokens.split_last() else {
        return Err("the whole request cannot be swept".to_string());
    };
    let missing = || format!("`{}` does not exist in the request", shown(parents));
    match doc.pointer_mut(&shown(parents)).ok_or_else(missing)? {
        Value::Object(map) => {
            map.insert(last.clone(), value);
        }
        Value::Array(items) => {
            let i = index(last, items.len()).ok_or_else(missing)?;
            items[i] = value;
        }
        _ => return Err(missing()),
    }
    Ok(())
}

/// Check, without changing `doc`, that [`set`] could set the member `tokens` names.
pub fn check_parent(doc: &Value, tokens: &[String]) -> Result<(), String> {
    let Some((last, parents)) = tokens.split_last() else {
        return Err("the whole request cannot be swept".to_string());
    };
    let mut node = doc;
    for (depth, token) in parents.iter().enumerate() {
        let here = || shown(&tokens[..=depth]);
        node = match node {
            Value::Object(map) => {
                map.get(token).ok_or_else(|| format!("`{}` does not exist in the request", here()))?
            }
            Value::Array(items) => index(token, items.len())
                .map(|i| &items[i])
                .ok_or_else(|| format!("`{}` is not an element of its array", here()))?,
            _ => return Err(format!("`{}` has no members: its parent is not an object or array", here())),
        };
    }
    match node {
        Value::Object(_) => Ok(()),
        Value::Array(items) => index(last, items.len())
            .map(drop)
            .ok_or_else(|| format!("`{}` is not an element of its array ({} elements)", shown(tokens), items.len())),
        _ => Err(format!("`{}` has no members: its parent is not an object or array", shown(tokens))),
    }
}

/// An array index token (RFC 6901: digits, no leading zero) below `len`.
fn index(token: &str, len: usize) -> Option<usize> {
    let canonical = token == "0" || (!token.starts_with('0') && token.bytes().all(|b| b.is_ascii_digit()));
    token.parse::<usize>().ok().filter(|&i| canonical && i < len)
}

fn shown(tokens: &[String]) -> String {
    tokens.iter().map(|t| format!("/{}", t.replace('~', "~0").replace('/', "~1"))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn parses_escapes_and_refuses_non_pointers() {
        assert_eq!(parse("/a~1b/c~0d/0").unwrap(), vec!["a/b", "c~d", "0"]);
        assert_eq!(parse("/").unwrap(), vec![""]);
        assert!(parse("a/b").is_err());
        assert!(parse("").is_err());
        assert!(parse("/a~2").is_err());
    }

    #[test]
    fn sets_existing_and_new_members_and_array_elements() {
        let mut doc = json!({"design": {"home": [0, 0, 0.45]}, "time": {}});
        set(&mut doc, &parse("/design/home/2").unwrap(), json!(0.5)).unwrap();
        set(&mut doc, &parse("/time/step").unwrap(), json!(0.01)).unwrap();
        assert_eq!(doc, json!({"design": {"home": [0, 0, 0.5]}, "time": {"step": 0.01}}));
        assert!(set(&mut doc, &parse("/design/home/3").unwrap(), json!(1)).is_err());
        assert!(set(&mut doc, &parse("/design/home/01").unwrap(), json!(1)).is_err());
        let e = set(&mut doc, &parse("/crushing/chamber/feed_level").unwrap(), json!(1)).unwrap_err();
        assert!(e.contains("`/crushing` does not exist"), "{e}");
        assert!(set(&mut doc, &parse("/time/step/x").unwrap(), json!(1)).is_err());
    }
}
