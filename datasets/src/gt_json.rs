//! Real test frames listed in a `gt.json` file (e.g. `../shared/ycb/real/0050/gt.json`): per frame its colour PNG,
//! optional depth PNG, its own `K` and image size, and the ground-truth `T_cam_obj` of each object by name.
//!
//! The format (one JSON object): `{"doc": "...", "frames": [{"video": "0050", "frame": 629, "color":
//! "000629-color.png", "depth": "000629-depth.png" | null, "K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "width": 640,
//! "height": 480, "objects": {"003_cracker_box": [[4×4 row-major]], ...}}, ...]}`. Poses are object → camera in
//! metres, in the YCB-Video model frame Y; image paths are relative to the file's folder; depth is a uint16 PNG
//! with metres = value / `factor_depth` (a per-frame field, default 10000 as in YCB-Video).
//!
//! Every error names the file and the field (`gt.json: frames[1].K: ...`). [`GtJson::frame`] decodes one frame
//! into the same [`Frame`] the [`crate::sequence`] readers produce, so anything that takes a YCB-Video frame
//! takes these.

use crate::error::{read_json, DatasetError, Result};
use crate::image_io::{read_color, read_depth_png};
use crate::models::ModelFrame;
use crate::sequence::{Frame, FrameObject};
use geometry::{pose_from_rt, Intrinsics, Pose};
use nalgebra::{Matrix3, Vector3};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// YCB-Video's depth scale: metres = PNG value / 10000.
pub const DEFAULT_FACTOR_DEPTH: f64 = 10000.0;

/// One frame of a `gt.json` file.
#[derive(Debug, Clone, PartialEq)]
pub struct GtFrame {
    /// Video id (e.g. `"0050"`).
    pub video: String,
    /// Frame number (1-based, as in the file names).
    pub frame: u32,
    /// Colour PNG, resolved against the file's folder.
    pub color: PathBuf,
    /// Depth PNG, resolved against the file's folder; `None` when the frame has no depth.
    pub depth: Option<PathBuf>,
    /// Depth scale: metres = value / `factor_depth`.
    pub factor_depth: f64,
    /// The frame's camera (from `K`, `width`, `height`).
    pub intrinsics: Intrinsics,
    /// Ground-truth `T_cam_obj` per object name, metres, frame Y.
    pub objects: BTreeMap<String, Pose>,
}

/// A parsed `gt.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct GtJson {
    /// The file it was read from.
    pub path: PathBuf,
    /// Its frames, in file order.
    pub frames: Vec<GtFrame>,
}

fn bad(path: &Path, field: &str, msg: impl Into<String>) -> DatasetError {
    DatasetError::invalid(path, field, msg)
}

fn get<'a>(path: &Path, obj: &'a Value, at: &str, key: &str) -> Result<&'a Value> {
    obj.get(key).ok_or_else(|| bad(path, &format!("{at}.{key}"), "missing"))
}

fn string(path: &Path, v: &Value, field: &str) -> Result<String> {
    v.as_str()
        .map(str::to_string)
        .ok_or_else(|| bad(path, field, format!("expected a string, got {v}")))
}

fn positive_int(path: &Path, v: &Value, field: &str) -> Result<u32> {
    v.as_u64()
        .filter(|&n| n > 0 && n <= u32::MAX as u64)
        .map(|n| n as u32)
        .ok_or_else(|| bad(path, field, format!("expected a positive integer, got {v}")))
}

/// A `rows × cols` matrix of finite numbers, row-major.
fn matrix(path: &Path, v: &Value, field: &str, rows: usize, cols: usize) -> Result<Vec<f64>> {
    let shape_err = || bad(path, field, format!("expected a {rows}×{cols} array of numbers"));
    let r = v.as_array().filter(|r| r.len() == rows).ok_or_else(shape_err)?;
    let mut out = Vec::with_capacity(rows * cols);
    for row in r {
        let row = row.as_array().filter(|c| c.len() == cols).ok_or_else(shape_err)?;
        for x in row {
            match x.as_f64() {
                Some(f) if f.is_finite() => out.push(f),
                _ => return Err(bad(path, field, format!("{x} is not a finite number"))),
            }
        }
    }
    Ok(out)
}

fn intrinsics(path: &Path, v: &Value, field: &str, width: u32, height: u32) -> Result<Intrinsics> {
    let k = matrix(path, v, field, 3, 3)?;
    let k = Matrix3::from_row_slice(&k);
    if !(k[(0, 0)] > 0.0 && k[(1, 1)] > 0.0) {
        return Err(bad(path, field, "focal lengths must be positive"));
    }
    if k[(0, 1)] != 0.0 || k[(1, 0)] != 0.0 || k.row(2) != nalgebra::RowVector3::new(0.0, 0.0, 1.0) {
        return Err(bad(path, field, "expected [[fx,0,cx],[0,fy,cy],[0,0,1]] (no skew)"));
    }
    Ok(Intrinsics::from_matrix(&k, width, height))
}

/// A 4×4 row-major rigid transform; its rotation must be orthonormal to `1e-3` (the files carry 6 decimals) and
/// its origin in front of the camera.
fn pose(path: &Path, v: &Value, field: &str) -> Result<Pose> {
    let m = matrix(path, v, field, 4, 4)?;
    if m[12..16] != [0.0, 0.0, 0.0, 1.0] {
        return Err(bad(path, field, "last row must be [0, 0, 0, 1]"));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let ortho = (r.transpose() * r - Matrix3::identity()).amax();
    if ortho > 1e-3 || r.determinant() < 0.0 {
        return Err(bad(
            path,
            field,
            format!("rotation is not orthonormal with det +1 (|RᵀR − I| = {ortho:.2e})"),
        ));
    }
    if m[11] <= 0.0 {
        return Err(bad(
            path,
            field,
            format!("the object's origin is behind the camera (z = {} m)", m[11]),
        ));
    }
    Ok(pose_from_rt(r, Vector3::new(m[3], m[7], m[11])))
}

fn parse_frame(path: &Path, dir: &Path, v: &Value, at: &str) -> Result<GtFrame> {
    if !v.is_object() {
        return Err(bad(path, at, "expected an object"));
    }
    let width = positive_int(path, get(path, v, at, "width")?, &format!("{at}.width"))?;
    let height = positive_int(path, get(path, v, at, "height")?, &format!("{at}.height"))?;
    let depth = match get(path, v, at, "depth")? {
        Value::Null => None,
        d => Some(dir.join(string(path, d, &format!("{at}.depth"))?)),
    };
    let factor_depth = match v.get("factor_depth") {
        None | Some(Value::Null) => DEFAULT_FACTOR_DEPTH,
        Some(f) => f.as_f64().filter(|f| f.is_finite() && *f > 0.0).ok_or_else(|| {
            bad(
                path,
                &format!("{at}.factor_depth"),
                format!("expected a positive number, got {f}"),
            )
        })?,
    };
    let objs = get(path, v, at, "objects")?
        .as_object()
        .ok_or_else(|| bad(path, &format!("{at}.objects"), "expected an object of name → 4×4 pose"))?;
    let mut objects = BTreeMap::new();
    for (name, p) in objs {
        objects.insert(name.clone(), pose(path, p, &format!("{at}.objects.{name}"))?);
    }
    Ok(GtFrame {
        video: string(path, get(path, v, at, "video")?, &format!("{at}.video"))?,
        frame: positive_int(path, get(path, v, at, "frame")?, &format!("{at}.frame"))?,
        color: dir.join(string(path, get(path, v, at, "color")?, &format!("{at}.color"))?),
        depth,
        factor_depth,
        intrinsics: intrinsics(path, get(path, v, at, "K")?, &format!("{at}.K"), width, height)?,
        objects,
    })
}

impl GtJson {
    /// Reads and checks a `gt.json` file (not the images it names: [`GtJson::frame`] decodes those).
    pub fn read(path: &Path) -> Result<Self> {
        let v: Value = read_json(path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let frames = v
            .get("frames")
            .ok_or_else(|| bad(path, "frames", "missing"))?
            .as_array()
            .ok_or_else(|| bad(path, "frames", "expected an array"))?;
        let frames = frames
            .iter()
            .enumerate()
            .map(|(i, f)| parse_frame(path, dir, f, &format!("frames[{i}]")))
            .collect::<Result<Vec<_>>>()?;
        for (i, f) in frames.iter().enumerate() {
            if frames[..i].iter().any(|g| g.frame == f.frame && g.video == f.video) {
                return Err(bad(
                    path,
                    &format!("frames[{i}].frame"),
                    format!("frame {} of video {} listed twice", f.frame, f.video),
                ));
            }
        }
        Ok(GtJson {
            path: path.to_path_buf(),
            frames,
        })
    }

    /// The entry of frame `number` (the first one, whichever video).
    pub fn entry(&self, number: u32) -> Result<&GtFrame> {
        self.frames.iter().find(|f| f.frame == number).ok_or_else(|| {
            let have: Vec<String> = self.frames.iter().map(|f| f.frame.to_string()).collect();
            DatasetError::not_found_hint(
                &self.path,
                format!("frame {number}"),
                format!("it lists {}", have.join(", ")),
            )
        })
    }

    /// Decodes frame `number`: colour, depth (when listed), K, and the objects with their GT poses. With `classes`
    /// (`image_sets/classes.txt`), objects get their 1-based class index; unknown names get 0.
    pub fn frame(&self, number: u32, classes: Option<&[String]>) -> Result<Frame> {
        let e = self.entry(number)?;
        let color = read_color(&e.color)?;
        let (w, h) = color.dimensions();
        if (w, h) != (e.intrinsics.width, e.intrinsics.height) {
            return Err(bad(
                &e.color,
                "size",
                format!(
                    "{w}×{h} but {} says {}×{}",
                    self.path.display(),
                    e.intrinsics.width,
                    e.intrinsics.height
                ),
            ));
        }
        let depth = match &e.depth {
            Some(p) => {
                let d = read_depth_png(p, e.factor_depth)?;
                if (d.width, d.height) != (w, h) {
                    return Err(bad(
                        p,
                        "size",
                        format!("{}×{} but colour is {w}×{h}", d.width, d.height),
                    ));
                }
                Some(d)
            }
            None => None,
        };
        let objects = e
            .objects
            .iter()
            .map(|(name, p)| FrameObject {
                class_id: classes
                    .and_then(|c| c.iter().position(|n| n == name))
                    .map_or(0, |i| i as u32 + 1),
                name: Some(name.clone()),
                t_cam_obj: *p,
            })
            .collect();
        Ok(Frame {
            video: e.video.clone(),
            frame: e.frame,
            color,
            depth,
            label: None,
            intrinsics: e.intrinsics,
            depth_factor: e.factor_depth,
            objects,
            model_frame: ModelFrame::Y,
        })
    }
}
