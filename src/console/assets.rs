//! The page's files, embedded in the binary (no CDN, no build step): plain HTML, CSS and a
//! dependency-free script that draws the diagram and the chart as SVG.

pub const INDEX_HTML: &str = include_str!("assets/index.html");
pub const APP_JS: &str = include_str!("assets/app.js");
pub const STYLE_CSS: &str = include_str!("assets/style.css");
