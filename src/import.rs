//! Reading a folder of scenes for `grasplab import`: images, labels and metadata by name.
//!
//! Layout (what `grasplab synth` writes): `NAME.depth.png` or `NAME.depth.npy` (required),
//! `NAME.ir.png`, `NAME.rgb.png`/`.jpg`, `NAME.labels.json` (thesis JSON, SPEC §4),
//! `NAMEcpos.txt`/`NAMEcneg.txt` or `NAME.cpos.txt`/`NAME.cneg.txt` (Cornell), and
//! `NAME.json` with `depth_scale` and `fx`, and for a synthetic scene `family` (its world
//! family): such a scene goes into the folder `FOLDER/FAMILY` of the scene tree, so that
//! `dataset` and `eval` can select, leave out or group by family.

use std::path::Path;

use crate::camera::Camera;
use crate::imaging::{self, Limits};
use crate::ingest::SceneInput;
use crate::labels::{self, LabelClass};

/// Why a folder could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A file is malformed.
    #[error("{path}: {detail}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
}

fn read_opt(path: &Path) -> Result<Option<Vec<u8>>, ImportError> {
    match std::fs::read(path) {
        Ok(b) => Ok(Some(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(ImportError::Io { path: path.display().to_string(), source }),
    }
}

fn text_opt(path: &Path) -> Result<Option<String>, ImportError> {
    read_opt(path)?
        .map(|b| {
            String::from_utf8(b)
                .map_err(|_| ImportError::Format { path: path.display().to_string(), detail: "not UTF-8".into() })
        })
        .transpose()
}

/// The scene-tree folder of a scene imported into `folder` whose `.json` names `family`.
pub fn family_folder(folder: &str, family: Option<&str>) -> String {
    match family {
        Some(f) => format!("{}/{f}", folder.trim_end_matches('/')),
        None => folder.to_string(),
    }
}

/// Whether `name` may be a family (one folder level): 1–64 ASCII letters, digits, `-`, `_`.
fn valid_family(name: &str) -> bool {
    (1..=64).contains(&name.len()) && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// Reads every scene of `dir`, sorted by name, with labels validated against its size.
pub fn read_dir(dir: &Path, folder: &str, defaults: Camera) -> Result<Vec<(String, SceneInput)>, ImportError> {
    let io = |source| ImportError::Io { path: dir.display().to_string(), source };
    let mut names: Vec<(String, String)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let file = entry.map_err(io)?.file_name().to_string_lossy().into_owned();
        for ext in [".depth.png", ".depth.npy"] {
            if let Some(name) = file.strip_suffix(ext) {
                names.push((name.to_string(), file.clone()));
            }
        }
    }
    names.sort();
    let mut out = Vec::new();
    for (name, depth_file) in names {
        let at = |suffix: &str| dir.join(format!("{name}{suffix}"));
        let fmt = |path: &Path, detail: String| ImportError::Format { path: path.display().to_string(), detail };
        let depth = read_opt(&dir.join(&depth_file))?.unwrap_or_default();
        let mut cam = defaults;
        let mut family = None;
        if let Some(meta) = text_opt(&at(".json"))? {
            let v: serde_json::Value = serde_json::from_str(&meta).map_err(|e| fmt(&at(".json"), e.to_string()))?;
            cam.depth_scale = v.get("depth_scale").and_then(|x| x.as_f64()).unwrap_or(cam.depth_scale);
            cam.fx = v.get("fx").and_then(|x| x.as_f64()).unwrap_or(cam.fx);
            if let Some(f) = v.get("family").filter(|f| !f.is_null()) {
                let f = f.as_str().filter(|f| valid_family(f)).ok_or_else(|| {
                    fmt(&at(".json"), format!("family must be 1–64 letters, digits, '-' or '_', got {f}"))
                })?;
                family = Some(f.to_string());
            }
        }
        let rgb = match read_opt(&at(".rgb.png"))? {
            Some(b) => Some(b),
            None => read_opt(&at(".rgb.jpg"))?,
        };
        // Labels need the image size to validate.
        let size = imaging::decode_depth(&depth, cam.depth_scale, Limits::default())
            .map(|d| (d.width, d.height))
            .map_err(|e| fmt(&dir.join(&depth_file), e.to_string()))?;
        let mut raw: Vec<(LabelClass, [[f64; 2]; 4], std::path::PathBuf)> = Vec::new();
        if let Some(t) = text_opt(&at(".labels.json"))? {
            let parsed = labels::from_thesis_json(&t).map_err(|e| fmt(&at(".labels.json"), e.to_string()))?;
            raw.extend(parsed.into_iter().map(|(c, p)| (c, p, at(".labels.json"))));
        }
        for (class, suffixes) in
            [(LabelClass::Positive, ["cpos.txt", ".cpos.txt"]), (LabelClass::Negative, ["cneg.txt", ".cneg.txt"])]
        {
            for suffix in suffixes {
                if let Some(t) = text_opt(&at(suffix))? {
                    let rects = labels::from_cornell(&t).map_err(|e| fmt(&at(suffix), e.to_string()))?;
                    raw.extend(rects.into_iter().map(|p| (class, p, at(suffix))));
                }
            }
        }
        let labels = raw
            .into_iter()
            .enumerate()
            .map(|(i, (c, p, path))| {
                labels::validate(c, p, size.0, size.1).map_err(|e| fmt(&path, format!("label {i}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let ir = read_opt(&at(".ir.png"))?;
        let clean_depth = read_opt(&at(".depth-clean.png"))?;
        out.push((
            name.clone(),
            SceneInput {
                name: Some(name),
                folder: Some(family_folder(folder, family.as_deref())),
                depth,
                ir,
                rgb,
                depth_scale: Some(cam.depth_scale),
                fx: Some(cam.fx),
                labels,
                clean_depth,
            },
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64×48 flat scene `name` with metadata `meta`.
    fn write_scene(dir: &Path, name: &str, meta: &str) {
        let depth = imaging::DepthImage::new(64, 48, vec![700; 64 * 48], 0.001);
        std::fs::write(dir.join(format!("{name}.depth.png")), depth.to_png16().unwrap()).unwrap();
        std::fs::write(dir.join(format!("{name}.json")), meta).unwrap();
    }

    #[test]
    fn a_family_goes_into_its_own_folder() {
        let dir = tempfile::tempdir().unwrap();
        write_scene(dir.path(), "a", r#"{"depth_scale": 0.0001, "fx": 600, "family": "rings"}"#);
        write_scene(dir.path(), "b", r#"{"depth_scale": 0.001, "fx": 475}"#);
        write_scene(dir.path(), "c", r#"{"family": "links", "seed": 3, "generator": "x"}"#);
        let scenes = read_dir(dir.path(), "synth", Camera::default()).unwrap();
        let folders: Vec<(&str, &str)> =
            scenes.iter().map(|(n, s)| (n.as_str(), s.folder.as_deref().unwrap_or(""))).collect();
        assert_eq!(folders, [("a", "synth/rings"), ("b", "synth"), ("c", "synth/links")]);
        assert_eq!((scenes[0].1.depth_scale, scenes[0].1.fx), (Some(0.0001), Some(600.0)));
        assert_eq!(family_folder("synth/", Some("fins")), "synth/fins");

        write_scene(dir.path(), "d", r#"{"family": "../etc"}"#);
        let err = read_dir(dir.path(), "synth", Camera::default()).unwrap_err().to_string();
        assert!(err.contains("d.json") && err.contains("family"), "{err}");
    }
}
