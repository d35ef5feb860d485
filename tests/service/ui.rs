//! The cycle page (`/ui/`): served from the binary under its CSP, every asset it names served by
//! us, nothing inline; and the response shaping it relies on (decimated series, exact cards).
//! The page's drawing is checked in a browser by `scripts/ui_test.sh`.

use crate::common::*;
use axum::body::Body;
use axum::http::{header, Request};
use crusher_cycle::api::ui::CONTENT_SECURITY_POLICY;
use serde_json::{json, Value};

const FIGURES: [&str; 6] =
    ["leg-lengths", "leg-velocities", "leg-accelerations", "forces", "power", "size-distribution"];

fn header_of(reply: &Reply, name: header::HeaderName) -> Option<&str> {
    reply.headers.get(name).and_then(|v| v.to_str().ok())
}

fn text(reply: &Reply) -> String {
    String::from_utf8(reply.raw.clone()).expect("utf-8 body")
}

/// Every `src="…"` / `href="…"` value in the page.
fn references(html: &str) -> Vec<String> {
    let mut found = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').expect("closed attribute");
            found.push(rest[..end].to_string());
        }
    }
    found
}

#[tokio::test]
async fn the_page_is_served_with_its_policy_and_holds_every_figure() {
    let page = get("/ui/").await;
    assert_eq!(page.status, 200);
    assert_eq!(header_of(&page, header::CONTENT_TYPE), Some("text/html; charset=utf-8"));
    assert_eq!(header_of(&page, header::CONTENT_SECURITY_POLICY), Some(CONTENT_SECURITY_POLICY));
    assert_eq!(header_of(&page, header::X_CONTENT_TYPE_OPTIONS), Some("nosniff"));
    let html = text(&page);
    for figure in FIGURES {
        assert!(html.contains(&format!("data-figure=\"{figure}\"")), "figure {figure} missing");
    }
    assert!(html.contains("id=\"zones\""));
    // The CSP forbids inline code and styles: every script has a src, no style element or attribute.
    assert_eq!(html.matches("<script").count(), html.matches("<script src=\"/ui/").count());
    assert!(!html.contains("<style") && !html.contains(" style="), "inline style");
    for handler in ["onclick=", "onload=", "onchange=", "oninput=", "onerror=", "onsubmit=", "javascript:"] {
        assert!(!html.contains(handler), "inline handler {handler}");
    }

    let bare = get("/ui").await;
    assert_eq!(bare.status.as_u16(), 308);
    assert_eq!(header_of(&bare, header::LOCATION), Some("/ui/"));
}

#[tokio::test]
async fn every_asset_the_page_names_is_ours_and_served() {
    let html = text(&get("/ui/").await);
    let refs = references(&html);
    assert!(refs.len() >= 5, "{refs:?}");
    for r in refs {
        assert!(r.starts_with('/') && !r.starts_with("//"), "{r} is not on this server");
        let reply = get(&r).await;
        assert_eq!(reply.status, 200, "{r}");
        let ty = header_of(&reply, header::CONTENT_TYPE).unwrap_or("");
        let want = match r.rsplit('.').next() {
            Some("js") => "text/javascript",
            Some("css") => "text/css",
            Some("svg") => "image/svg+xml",
            _ => continue, // API links (/docs/, /openapi.json) are the API's own
        };
        assert!(ty.starts_with(want), "{r}: {ty}");
        assert_eq!(header_of(&reply, header::CONTENT_SECURITY_POLICY), Some(CONTENT_SECURITY_POLICY), "{r}");
        assert!(!reply.raw.is_empty());
    }
    // The script loads nothing by URL but the API's own paths.
    let js = text(&get("/ui/app.js").await);
    assert!(!js.contains("http://") && !js.contains("https://") && !js.contains("innerHTML"));
}

#[tokio::test]
async fn the_vendored_plot_library_is_the_pinned_one() {
    let js = text(&get("/ui/vendor/uplot-1.6.32/uPlot.iife.min.js").await);
    assert!(js.starts_with("/*! https://github.com/leeoniya/uPlot (v1.6.32) */"), "{}", &js[..80]);
    let licence = include_str!("../../ui/vendor/uplot-1.6.32/LICENSE");
    assert!(licence.contains("MIT License"));
}

#[tokio::test]
async fn the_page_is_compressed_like_the_api() {
    let request = Request::get("/ui/app.js").header(header::ACCEPT_ENCODING, "gzip").body(Body::empty()).unwrap();
    let reply = send(request).await;
    assert_eq!(header_of(&reply, header::CONTENT_ENCODING), Some("gzip"));
}

/// The page draws a decimated response and shows its summary: the summary, energies, size
/// reduction and chamber of the loaded example must be those of the full-resolution analysis.
#[tokio::test]
async fn a_decimated_loaded_cycle_keeps_every_card_exact() {
    let request: Value = serde_json::from_str(crusher_cycle::api::routes::LOADED_EXAMPLE).unwrap();
    let full = post_json("/v1/cycle", &request).await;
    assert_eq!(full.status, 200);
    let mut thin_request = request.clone();
    thin_request["output"] = json!({"every": 7});
    let thin = post_json("/v1/cycle", &thin_request).await;
    assert_eq!(thin.status, 200, "{}", thin.short());
    let n = column(&full.body["t"]).len();
    assert_eq!(column(&thin.body["t"]).len(), (n - 1) / 7 + 1);
    assert_eq!(column(&thin.body["legs"][3]["force_no_load"]).len(), (n - 1) / 7 + 1);
    for section in ["summary", "energy", "size_reduction", "chamber"] {
        assert!(full.body[section].is_object(), "{section} in the loaded example");
        assert_eq!(thin.body[section], full.body[section], "{section}");
    }
}
