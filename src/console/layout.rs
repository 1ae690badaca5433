//! Where the diagram draws each substation: the dataset's `grid_layout.json` (grid2op's
//! format, `{"sub_name": [x, y], …}`), checked against the grid's substation names; substations
//! it does not place (or a grid without the file) go on a circle, and the layout says which.

use std::path::Path;

use serde::Serialize;

use crate::msgs::GridInfo;

/// Larger layout files are refused before reading (the shipped ones are a few KB).
pub const MAX_LAYOUT_BYTES: u64 = 4 << 20;

#[derive(Debug, thiserror::Error)]
pub enum LayoutError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {len} bytes, more than the {MAX_LAYOUT_BYTES} a layout may have")]
    TooLarge { path: String, len: u64 },
    #[error("{path}: not a JSON object of substation name → [x, y]: {why}")]
    Format { path: String, why: String },
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SubstationPlace {
    pub name: String,
    pub x: f64,
    pub y: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Layout {
    pub substations: Vec<SubstationPlace>,
    /// `grid_layout.json`, or `circle` when the file is absent.
    pub source: String,
    /// Substations the file does not place (drawn on a circle).
    pub unplaced: Vec<String>,
}

/// The coordinates a layout file gives, and the file.
#[derive(Clone, Debug, PartialEq)]
pub struct Coords {
    pub file: String,
    pub places: Vec<(String, f64, f64)>,
}

/// Reads `dataset/grid_layout.json` when it exists; a file that is there but broken is an
/// error (the console says which file and why rather than drawing something else).
pub fn read_coords(dataset: Option<&Path>) -> Result<Option<Coords>, LayoutError> {
    match dataset.map(|d| d.join("grid_layout.json")) {
        Some(f) if f.is_file() => Ok(Some(Coords {
            file: f.display().to_string(),
            places: read(&f)?,
        })),
        _ => Ok(None),
    }
}

/// `read_coords` then `place`.
pub fn load(dataset: Option<&Path>, info: &GridInfo) -> Result<Layout, LayoutError> {
    Ok(place(info, read_coords(dataset)?.as_ref()))
}

fn read(path: &Path) -> Result<Vec<(String, f64, f64)>, LayoutError> {
    let shown = path.display().to_string();
    let io = |source| LayoutError::Io {
        path: shown.clone(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_LAYOUT_BYTES {
        return Err(LayoutError::TooLarge { path: shown, len });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    let format = |why: String| LayoutError::Format {
        path: shown.clone(),
        why,
    };
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format(e.to_string()))?;
    let obj = value
        .as_object()
        .ok_or_else(|| format("the top level is not an object".into()))?;
    let mut out = Vec::with_capacity(obj.len());
    for (name, xy) in obj {
        let pair = xy.as_array().filter(|a| a.len() == 2);
        let nums = pair.and_then(|a| Some((a[0].as_f64()?, a[1].as_f64()?)));
        match nums {
            Some((x, y)) if x.is_finite() && y.is_finite() => out.push((name.clone(), x, y)),
            _ => {
                return Err(format(format!(
                    "{name}: {xy} is not [x, y] with finite numbers"
                )));
            }
        }
    }
    Ok(out)
}

/// Each substation of `info` at its place in `coords`, or on a circle.
pub fn place(info: &GridInfo, coords: Option<&Coords>) -> Layout {
    let n = info.sub_names.len().max(1) as f64;
    let mut unplaced = Vec::new();
    let substations = info
        .sub_names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let found = coords.and_then(|c| c.places.iter().find(|(n, _, _)| n == name));
            let (x, y) = match found {
                Some((_, x, y)) => (*x, *y),
                None => {
                    unplaced.push(name.clone());
                    let a = std::f64::consts::TAU * k as f64 / n;
                    (300.0 * a.cos(), 300.0 * a.sin())
                }
            };
            SubstationPlace {
                name: name.clone(),
                x,
                y,
            }
        })
        .collect();
    let source = coords.map_or_else(|| "circle".to_string(), |c| c.file.clone());
    Layout {
        substations,
        source,
        unplaced,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(names: &[&str]) -> GridInfo {
        GridInfo {
            sub_names: names.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn shipped_layout_places_every_substation() {
        let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/rte_case14_realistic");
        let names: Vec<String> = (0..14).map(|k| format!("sub_{k}")).collect();
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let l = load(Some(&d), &info(&refs)).unwrap();
        assert!(l.unplaced.is_empty(), "{:?}", l.unplaced);
        // grid2op's file: sub_0 at (-280, -81).
        assert_eq!((l.substations[0].x, l.substations[0].y), (-280.0, -81.0));
    }

    #[test]
    fn broken_layout_is_an_error_naming_the_entry() {
        let dir = std::env::temp_dir().join(format!("gs-layout-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("grid_layout.json"), r#"{"sub_0": [1.0, "x"]}"#).unwrap();
        let e = load(Some(&dir), &info(&["sub_0"])).unwrap_err().to_string();
        assert!(e.contains("sub_0") && e.contains("grid_layout.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_file_draws_a_circle_and_says_so() {
        let l = load(None, &info(&["a", "b"])).unwrap();
        assert_eq!(l.source, "circle");
        assert_eq!(l.unplaced, vec!["a", "b"]);
    }
}
