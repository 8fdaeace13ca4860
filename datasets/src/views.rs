//! Training views (`transforms.json` + RGB PNG + z-depth EXR + mask PNG) as written by `render_scripts.views`.
//!
//! Layout of a views folder:
//! ```text
//! transforms.json    nerfstudio fields (fl_x, fl_y, cx, cy, w, h; cx/cy with pixel centres at i+0.5) plus
//!                    object, model_frame "Y", renderer, split, background, aabb_obj, mesh_sha256, and per frame
//!                    file_path, transform_matrix (camera-to-world, OpenGL axes), K (OpenCV, pixel centres at
//!                    integers), T_cam_obj (4×4 row-major, OpenCV camera), depth_file_path, mask_file_path
//! rgb/NNNNNN.png     8-bit RGB on black
//! mask/NNNNNN.png    uint8, 0 / 255
//! depth/NNNNNN.exr   float32 channel `Z`, z-depth in metres, 0 = no surface
//! ```
//! We use each frame's `K` and `T_cam_obj` as given, and check them against the nerfstudio fields
//! (`fl_x = K₀₀`, `cx = K₀₂ + 0.5`, `transform_matrix = T_cam_obj⁻¹ · diag(1, −1, −1, 1)`), so that a file whose
//! conventions disagree is reported rather than silently misread.

use crate::error::{read_json, DatasetError, Result};
use crate::image_io::{read_color, read_depth_exr, read_label, DepthMap};
use geometry::{pose_from_rows, Intrinsics, Pose};
use image::{GrayImage, RgbImage};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One frame's entry in `transforms.json`.
#[derive(Debug, Clone, Deserialize)]
#[allow(non_snake_case)]
pub struct FrameMeta {
    /// RGB image, relative to the folder.
    pub file_path: String,
    /// Camera-to-world (world = object frame), OpenGL camera axes.
    pub transform_matrix: [[f64; 4]; 4],
    /// OpenCV intrinsics, pixel centres at integers.
    pub K: [[f64; 3]; 3],
    /// Object → OpenCV camera, row-major, metres.
    pub T_cam_obj: [[f64; 4]; 4],
    /// Z-depth EXR, relative to the folder (optional).
    #[serde(default)]
    pub depth_file_path: Option<String>,
    /// Mask PNG, relative to the folder.
    pub mask_file_path: String,
}

/// The fields of `transforms.json` we use.
#[derive(Debug, Clone, Deserialize)]
pub struct ViewsMeta {
    /// YCB object name.
    pub object: String,
    /// Model frame of the poses and AABB; must be `"Y"`.
    pub model_frame: String,
    /// Renderer that made the views.
    #[serde(default)]
    pub renderer: String,
    /// `train` or `test`.
    #[serde(default)]
    pub split: String,
    /// Focal length x (nerfstudio), pixels.
    pub fl_x: f64,
    /// Focal length y (nerfstudio), pixels.
    pub fl_y: f64,
    /// Principal point x, nerfstudio convention (OpenCV cx + 0.5).
    pub cx: f64,
    /// Principal point y, nerfstudio convention (OpenCV cy + 0.5).
    pub cy: f64,
    /// Image width, pixels.
    pub w: u32,
    /// Image height, pixels.
    pub h: u32,
    /// Background colour (must be black for object-only NeRFs).
    #[serde(default)]
    pub background: Option<[f64; 3]>,
    /// Object AABB `[[min xyz], [max xyz]]`, metres, frame Y.
    pub aabb_obj: [[f64; 3]; 2],
    /// SHA-256 of the source mesh.
    #[serde(default)]
    pub mesh_sha256: String,
    /// The frames.
    pub frames: Vec<FrameMeta>,
}

/// The images of one view.
#[derive(Debug, Clone)]
pub struct ViewImages {
    /// RGB.
    pub rgb: RgbImage,
    /// Mask, 0 / 255.
    pub mask: GrayImage,
    /// Z-depth, metres (when the frame has a depth file).
    pub depth: Option<DepthMap>,
}

/// A views folder: its metadata, checked, and lazy access to the images.
#[derive(Debug, Clone)]
pub struct ViewSet {
    /// The folder.
    pub dir: PathBuf,
    /// `transforms.json`.
    pub meta: ViewsMeta,
}

impl ViewSet {
    /// Reads and checks `dir/transforms.json`.
    pub fn open(dir: &Path) -> Result<Self> {
        let path = dir.join("transforms.json");
        if !path.is_file() {
            return Err(DatasetError::not_found_hint(
                &path,
                "transforms.json",
                "render views with `python -m render_scripts.views --object <obj> --out <dir>`",
            ));
        }
        let meta: ViewsMeta = read_json(&path)?;
        let bad = |field: String, msg: String| DatasetError::invalid(&path, field, msg);
        if meta.model_frame != "Y" {
            return Err(bad(
                "model_frame".into(),
                format!("expected \"Y\", found {:?}", meta.model_frame),
            ));
        }
        if meta.w == 0 || meta.h == 0 {
            return Err(bad("w/h".into(), "image size is zero".into()));
        }
        if let Some(bg) = meta.background {
            if bg.iter().any(|v| *v != 0.0) {
                return Err(bad("background".into(), format!("must be black, found {bg:?}")));
            }
        }
        let [lo, hi] = meta.aabb_obj;
        if (0..3).any(|d| {
            lo[d].partial_cmp(&hi[d]) != Some(std::cmp::Ordering::Less) || !lo[d].is_finite() || !hi[d].is_finite()
        }) {
            return Err(bad("aabb_obj".into(), format!("not a box: {:?}", meta.aabb_obj)));
        }
        if meta.frames.is_empty() {
            return Err(bad("frames".into(), "no frames".into()));
        }
        for (i, f) in meta.frames.iter().enumerate() {
            let k = &f.K;
            let tol = 1e-3;
            if (k[0][0] - meta.fl_x).abs() > tol
                || (k[1][1] - meta.fl_y).abs() > tol
                || (k[0][2] + 0.5 - meta.cx).abs() > tol
                || (k[1][2] + 0.5 - meta.cy).abs() > tol
            {
                return Err(bad(
                    format!("frames[{i}].K"),
                    format!(
                        "disagrees with fl_x/fl_y/cx/cy = {}/{}/{}/{} (cx, cy must be OpenCV + 0.5)",
                        meta.fl_x, meta.fl_y, meta.cx, meta.cy
                    ),
                ));
            }
            let t = pose_from_rows(&f.T_cam_obj);
            let r = t.rotation.matrix();
            let ortho = (r.transpose() * r - nalgebra::Matrix3::identity()).norm();
            if !geometry::pose_is_finite(&t) || ortho > 1e-4 || (r.determinant() - 1.0).abs() > 1e-4 {
                return Err(bad(format!("frames[{i}].T_cam_obj"), "not a rigid transform".into()));
            }
            let c2w_gl =
                t.inverse().to_homogeneous() * nalgebra::Matrix4::from_diagonal(&[1.0, -1.0, -1.0, 1.0].into());
            let m = &f.transform_matrix;
            let diff = (0..4)
                .flat_map(|a| (0..4).map(move |b| (a, b)))
                .map(|(a, b)| (c2w_gl[(a, b)] - m[a][b]).abs());
            if diff.fold(0.0, f64::max) > 1e-4 {
                return Err(bad(
                    format!("frames[{i}].transform_matrix"),
                    "is not T_cam_obj⁻¹·diag(1,−1,−1,1) (OpenGL camera-to-world)".into(),
                ));
            }
        }
        Ok(ViewSet {
            dir: dir.to_path_buf(),
            meta,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.meta.frames.len()
    }

    /// True when there are no frames (never, for an opened set).
    pub fn is_empty(&self) -> bool {
        self.meta.frames.is_empty()
    }

    /// OpenCV intrinsics of frame `i` (panics when `i ≥ len()`).
    pub fn intrinsics(&self, i: usize) -> Intrinsics {
        let k = &self.meta.frames[i].K;
        Intrinsics {
            fx: k[0][0],
            fy: k[1][1],
            cx: k[0][2],
            cy: k[1][2],
            width: self.meta.w,
            height: self.meta.h,
        }
    }

    /// `T_cam_obj` of frame `i` (panics when `i ≥ len()`).
    pub fn pose(&self, i: usize) -> Pose {
        pose_from_rows(&self.meta.frames[i].T_cam_obj)
    }

    /// Object AABB `(min, max)`, metres, frame Y.
    pub fn aabb(&self) -> ([f64; 3], [f64; 3]) {
        (self.meta.aabb_obj[0], self.meta.aabb_obj[1])
    }

    /// Reads the images of frame `i`, checking their sizes (panics when `i ≥ len()`).
    pub fn load(&self, i: usize) -> Result<ViewImages> {
        let f = &self.meta.frames[i];
        let (w, h) = (self.meta.w, self.meta.h);
        let rgb_path = self.dir.join(&f.file_path);
        let rgb = read_color(&rgb_path)?;
        let size_err = |p: &Path, (a, b): (u32, u32)| {
            DatasetError::invalid(p, "size", format!("{a}×{b}, transforms.json says {w}×{h}"))
        };
        if rgb.dimensions() != (w, h) {
            return Err(size_err(&rgb_path, rgb.dimensions()));
        }
        let mask_path = self.dir.join(&f.mask_file_path);
        let mask = read_label(&mask_path)?;
        if mask.dimensions() != (w, h) {
            return Err(size_err(&mask_path, mask.dimensions()));
        }
        let depth = match &f.depth_file_path {
            Some(p) => {
                let path = self.dir.join(p);
                let d = read_depth_exr(&path)?;
                if (d.width, d.height) != (w, h) {
                    return Err(size_err(&path, (d.width, d.height)));
                }
                Some(d)
            }
            None => None,
        };
        Ok(ViewImages { rgb, mask, depth })
    }
}

impl ViewSet {
    /// View `i` as a one-object tracking frame: video `views`, frame number `i`, the object as class 1 at the view's
    /// pose (model frame Y), with the view's colour, mask as label and depth (when it has one; depth factor 1).
    pub fn frame(&self, i: usize) -> Result<crate::sequence::Frame> {
        let img = self.load(i)?;
        Ok(crate::sequence::Frame {
            video: "views".into(),
            frame: i as u32,
            color: img.rgb,
            depth: img.depth,
            label: Some(img.mask),
            intrinsics: self.intrinsics(i),
            depth_factor: 1.0,
            objects: vec![crate::sequence::FrameObject {
                class_id: 1,
                name: Some(self.meta.object.clone()),
                t_cam_obj: self.pose(i),
            }],
            model_frame: crate::models::ModelFrame::Y,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::pose_to_rows;
    use nalgebra::Vector3;

    fn write_exr(path: &Path, w: usize, h: usize, z: &[f32]) {
        use exr::prelude::*;
        let pixels = SpecificChannels::build()
            .with_channel("Z")
            .with_pixel_fn(|p: Vec2<usize>| (z[p.1 * w + p.0],));
        Image::from_channels((w, h), pixels).write().to_file(path).unwrap();
    }

    /// A 2-frame views folder: K with cx, cy off-centre, a square object with depth 0.5 m.
    fn make_folder(dir: &Path) -> serde_json::Value {
        let (w, h) = (8u32, 6u32);
        for sub in ["rgb", "mask", "depth"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let k = [[50.0, 0.0, 3.2], [0.0, 51.0, 2.7], [0.0, 0.0, 1.0]];
        let mut frames = Vec::new();
        for i in 0..2 {
            let t = geometry::pose_from_quat(0.9, 0.1 * i as f64, 0.2, -0.1, Vector3::new(0.01, 0.0, 0.5));
            let c2w = t.inverse().to_homogeneous() * nalgebra::Matrix4::from_diagonal(&[1.0, -1.0, -1.0, 1.0].into());
            let c2w: Vec<Vec<f64>> = (0..4).map(|a| (0..4).map(|b| c2w[(a, b)]).collect()).collect();
            let mut rgb = RgbImage::new(w, h);
            let mut mask = GrayImage::new(w, h);
            let mut z = vec![0f32; (w * h) as usize];
            for y in 2..4 {
                for x in 3..6 {
                    rgb.put_pixel(x, y, image::Rgb([200, 100, 50 + i as u8]));
                    mask.put_pixel(x, y, image::Luma([255]));
                    z[(y * w + x) as usize] = 0.5;
                }
            }
            rgb.save(dir.join(format!("rgb/{i:06}.png"))).unwrap();
            mask.save(dir.join(format!("mask/{i:06}.png"))).unwrap();
            write_exr(&dir.join(format!("depth/{i:06}.exr")), w as usize, h as usize, &z);
            frames.push(serde_json::json!({
                "file_path": format!("rgb/{i:06}.png"),
                "transform_matrix": c2w,
                "K": k,
                "T_cam_obj": pose_to_rows(&t),
                "depth_file_path": format!("depth/{i:06}.exr"),
                "mask_file_path": format!("mask/{i:06}.png"),
            }));
        }
        let meta = serde_json::json!({
            "object": "test_obj", "model_frame": "Y", "renderer": "test", "split": "train",
            "fl_x": 50.0, "fl_y": 51.0, "cx": 3.7, "cy": 3.2, "w": w, "h": h,
            "background": [0, 0, 0], "aabb_obj": [[-0.05, -0.04, -0.03], [0.05, 0.04, 0.03]],
            "mesh_sha256": "ab".repeat(32), "frames": frames,
        });
        std::fs::write(dir.join("transforms.json"), meta.to_string()).unwrap();
        meta
    }

    #[test]
    fn reads_a_views_folder() {
        let dir = tempfile::tempdir().unwrap();
        make_folder(dir.path());
        let v = ViewSet::open(dir.path()).unwrap();
        assert_eq!(v.len(), 2);
        let k = v.intrinsics(1);
        assert_eq!(
            (k.fx, k.fy, k.cx, k.cy, k.width, k.height),
            (50.0, 51.0, 3.2, 2.7, 8, 6)
        );
        assert!((v.pose(0).translation.vector.z - 0.5).abs() < 1e-12);
        let im = v.load(1).unwrap();
        assert_eq!(im.rgb.get_pixel(4, 3).0, [200, 100, 51]);
        assert_eq!(im.mask.get_pixel(4, 3).0, [255]);
        assert_eq!(im.mask.get_pixel(0, 0).0, [0]);
        let d = im.depth.unwrap();
        assert_eq!(d.get(4, 3), 0.5);
        assert_eq!(d.get(0, 0), 0.0);
        assert_eq!(v.aabb().0, [-0.05, -0.04, -0.03]);
    }

    #[test]
    fn reports_inconsistent_metadata_with_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let meta = make_folder(dir.path());
        let write = |m: &serde_json::Value| std::fs::write(dir.path().join("transforms.json"), m.to_string()).unwrap();
        // cx in the OpenCV convention instead of nerfstudio's +0.5.
        let mut m = meta.clone();
        m["cx"] = serde_json::json!(3.2);
        write(&m);
        let e = ViewSet::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains("frames[0].K") && e.contains("transforms.json"), "{e}");
        // transform_matrix in OpenCV axes (not OpenGL).
        let mut m = meta.clone();
        let t = pose_from_rows(&serde_json::from_value(m["frames"][1]["T_cam_obj"].clone()).unwrap());
        let inv = t.inverse().to_homogeneous();
        m["frames"][1]["transform_matrix"] = serde_json::json!((0..4)
            .map(|a| (0..4).map(|b| inv[(a, b)]).collect::<Vec<_>>())
            .collect::<Vec<_>>());
        write(&m);
        let e = ViewSet::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains("frames[1].transform_matrix"), "{e}");
        let mut m = meta.clone();
        m["model_frame"] = serde_json::json!("G");
        write(&m);
        assert!(ViewSet::open(dir.path())
            .unwrap_err()
            .to_string()
            .contains("model_frame"));
        // Missing image file and missing folder.
        write(&meta);
        std::fs::remove_file(dir.path().join("mask/000001.png")).unwrap();
        let v = ViewSet::open(dir.path()).unwrap();
        assert!(v.load(0).is_ok());
        assert!(v.load(1).unwrap_err().to_string().contains("000001.png"));
        assert!(matches!(
            ViewSet::open(&dir.path().join("none")),
            Err(DatasetError::NotFound { .. })
        ));
    }
}
