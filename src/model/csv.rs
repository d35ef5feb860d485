//! Parser for sampled trajectories in the seed's Table 2 layout (an ADAMS export), by hand.
//!
//! A header row naming the columns `Time, AX, AY, AZ, DX, DY, DZ` (any order, case-insensitive,
//! optional units in brackets or parentheses such as `DX (mm)` are ignored), then one row per
//! sample, values in any float notation (`1.9980E+01`, `0.01`, `-3.6704E-16`). Separator: comma,
//! semicolon or tab (taken from the header). Blank lines, a UTF-8 BOM and CRLF line ends are
//! accepted.
//!
//! The seed's column order differs from the pose order `[x, y, z, α, β, γ]` (MODEL.md §1): the
//! parser maps AX → α, AY → β, AZ → γ, DX → x, DY → y, DZ → z. Values are returned in the units
//! of the file; scaling (mm, deg) and the reference point (home) are the caller's
//! [`crate::model::trajectory::SampleConversion`].

use crate::model::math::Vec6;
use crate::model::validation::ValidationError;

/// Column names of Table 2, and the pose index each maps to (`None` for time).
const COLUMNS: [(&str, Option<usize>); 7] = [
    ("time", None),
    ("ax", Some(3)),
    ("ay", Some(4)),
    ("az", Some(5)),
    ("dx", Some(0)),
    ("dy", Some(1)),
    ("dz", Some(2)),
];

/// The rows of a Table 2 file, pose columns already in pose order (file units).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleTable {
    /// Time column (s).
    pub t: Vec<f64>,
    /// `[DX, DY, DZ, AX, AY, AZ]` per row: `[x, y, z, α, β, γ]` in the file's units.
    pub pose: Vec<Vec6>,
}

/// Parse a Table 2 CSV. Errors have an empty field (the caller names the CSV's field) and a
/// reason with the line number and column. At most `max_rows` data rows are read.
pub fn parse_sample_table(text: &str, max_rows: usize) -> Result<SampleTable, ValidationError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (header_index, header) = lines.next().ok_or_else(|| {
        ValidationError::new("", "the CSV is empty: expected a header row Time, AX, AY, AZ, DX, DY, DZ")
    })?;
    let separator = [',', ';', '\t'].into_iter().find(|s| header.contains(*s)).unwrap_or(',');

    // slot[c] = index in COLUMNS of the file's column c.
    let mut slot = Vec::new();
    let mut seen = [false; 7];
    for raw in header.split(separator) {
        let name = column_name(raw);
        match COLUMNS.iter().position(|(n, _)| *n == name) {
            Some(i) if seen[i] => {
                return Err(ValidationError::new("", format!("line {}: column `{}` appears twice", header_index + 1, raw.trim())))
            }
            Some(i) => {
                seen[i] = true;
                slot.push(i);
            }
            None => {
                return Err(ValidationError::new(
                    "",
                    format!(
                        "line {}: unknown column `{}`; the header must name Time, AX, AY, AZ (rad), DX, DY, DZ (mm) as in seed Table 2",
                        header_index + 1,
                        raw.trim()
                    ),
                ))
            }
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(ValidationError::new(
            "",
            format!("line {}: column `{}` is missing from the header", header_index + 1, display_name(missing)),
        ));
    }

    let mut table = SampleTable { t: Vec::new(), pose: Vec::new() };
    for (index, line) in lines {
        if table.t.len() >= max_rows {
            return Err(ValidationError::new(
                "",
                format!("more than {max_rows} rows: at most {max_rows} samples are allowed per request"),
            ));
        }
        let mut time = f64::NAN;
        let mut pose = Vec6::zeros();
        let mut count = 0;
        for (c, field) in line.split(separator).enumerate() {
            let Some(&i) = slot.get(c) else {
                return Err(ValidationError::new("", format!("line {}: more than {} values", index + 1, slot.len())));
            };
            let value = parse_number(field).ok_or_else(|| {
                ValidationError::new(
                    "",
                    format!(
                        "line {}, column {}: `{}` is not a finite number",
                        index + 1,
                        display_name(i),
                        field.trim()
                    ),
                )
            })?;
            match COLUMNS[i].1 {
                None => time = value,
                Some(j) => pose[j] = value,
            }
            count += 1;
        }
        if count != slot.len() {
            return Err(ValidationError::new(
                "",
                format!("line {}: {count} values, expected {}", index + 1, slot.len()),
            ));
        }
        table.t.push(time);
        table.pose.push(pose);
    }
    Ok(table)
}

/// Lower-case column name without surrounding quotes/spaces and without a unit suffix.
fn column_name(raw: &str) -> String {
    let name = raw.trim().trim_matches('"').trim();
    let name = name.split(['(', '[']).next().unwrap_or(name).trim();
    name.to_ascii_lowercase()
}

fn display_name(i: usize) -> &'static str {
    ["Time", "AX", "AY", "AZ", "DX", "DY", "DZ"][i]
}

/// A finite decimal number; `inf`/`NaN` are refused.
fn parse_number(field: &str) -> Option<f64> {
    let s = field.trim().trim_matches('"').trim();
    let looks_numeric = s.bytes().all(|b| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'e' | b'E'));
    if s.is_empty() || !looks_numeric {
        return None;
    }
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_columns_to_pose_order() {
        let t = parse_sample_table("Time,AX,AY,AZ,DX,DY,DZ\r\n1.0E-02,1,2,3,4,5,6\r\n", 10).unwrap();
        assert_eq!(t.t, vec![0.01]);
        assert_eq!(t.pose[0], Vec6::new(4.0, 5.0, 6.0, 1.0, 2.0, 3.0));
        let t = parse_sample_table("dz;dy;dx;az;ay;ax;time (s)\n6;5;4;3;2;1;0.5\n", 10).unwrap();
        assert_eq!((t.t[0], t.pose[0]), (0.5, Vec6::new(4.0, 5.0, 6.0, 1.0, 2.0, 3.0)));
    }

    #[test]
    fn reports_line_and_column() {
        let e = parse_sample_table("Time,AX,AY,AZ,DX,DY,DZ\n0,0,0,0,x,0,0\n", 10).unwrap_err();
        assert!(e.reason.contains("line 2, column DX"), "{}", e.reason);
        assert!(parse_sample_table("Time,AX,AY,AZ,DX,DY\n", 10).unwrap_err().reason.contains("DZ"));
        assert!(parse_sample_table("Time,AX,AY,AZ,DX,DY,DZ\n0,0,0,0,0,0\n", 10)
            .unwrap_err()
            .reason
            .contains("6 values"));
        assert!(parse_sample_table("Time,AX,AY,AZ,DX,DY,DZ\n0,0,0,0,0,0,inf\n", 10).is_err());
        assert!(parse_sample_table("Time,AX,AY,AZ,DX,DY,DZ\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n", 1).is_err());
    }
}
