//! One streaming view over YCB-Video native videos and BOP scenes: a [`Sequence`] lists its frame numbers and
//! decodes one [`Frame`] at a time, so a 2,400-frame video is never held in memory.

use crate::bop::{read_scene_camera, read_scene_gt, BopCamera, BopGt};
use crate::error::{DatasetError, Result};
use crate::image_io::{read_color, read_depth_png, read_label, DepthMap};
use crate::image_sets::read_classes;
use crate::meta::read_meta;
use crate::models::{ModelFrame, ModelFrames};
use geometry::{Intrinsics, Pose};
use image::{GrayImage, RgbImage};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One object instance in a frame, with its ground-truth pose.
#[derive(Debug, Clone)]
pub struct FrameObject {
    /// YCB-Video class index / BOP obj id.
    pub class_id: u32,
    /// Object name when the dataset's class list is known.
    pub name: Option<String>,
    /// Ground-truth `T_cam_obj`, metres, in the frame's `model_frame`.
    pub t_cam_obj: Pose,
}

/// One decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Video / scene id.
    pub video: String,
    /// Frame number (YCB-Video: 1-based file number; BOP: im_id).
    pub frame: u32,
    /// Colour image, 8-bit RGB.
    pub color: RgbImage,
    /// Depth, metres, 0 = no measurement (None when the dataset has no depth for this frame).
    pub depth: Option<DepthMap>,
    /// Label image (class index per pixel, 0 = background), when present.
    pub label: Option<GrayImage>,
    /// Camera intrinsics of this frame.
    pub intrinsics: Intrinsics,
    /// Depth PNG scale of this frame: metres = value / depth_factor.
    pub depth_factor: f64,
    /// The objects with their GT poses.
    pub objects: Vec<FrameObject>,
    /// The model frame the poses refer to.
    pub model_frame: ModelFrame,
}

/// A video or scene whose frames are decoded on demand.
pub trait Sequence: Send + Sync {
    /// The video / scene id.
    fn id(&self) -> &str;
    /// The frame numbers, ascending.
    fn frame_numbers(&self) -> &[u32];
    /// Decodes one frame.
    fn frame(&self, number: u32) -> Result<Frame>;
    /// Streams every frame in order (each decoded when the iterator reaches it).
    fn frames(&self) -> Box<dyn Iterator<Item = Result<Frame>> + '_> {
        Box::new(self.frame_numbers().iter().map(move |n| self.frame(*n)))
    }
}

/// A YCB-Video native video folder (`data/NNNN/` or `data_syn/`).
#[derive(Debug, Clone)]
pub struct YcbVideoSequence {
    id: String,
    dir: PathBuf,
    numbers: Vec<u32>,
    classes: Option<Vec<String>>,
}

impl YcbVideoSequence {
    /// Opens video `video` of a YCB-Video root: `<root>/data/<video>`, or `<root>/data_syn` for `data_syn`.
    /// Class names come from `<root>/image_sets/classes.txt` when it exists.
    pub fn open(root: &Path, video: &str) -> Result<Self> {
        let dir = if video == "data_syn" {
            root.join("data_syn")
        } else {
            root.join("data").join(video)
        };
        let classes_path = root.join("image_sets/classes.txt");
        let classes = if classes_path.is_file() {
            Some(read_classes(&classes_path)?)
        } else {
            None
        };
        Self::open_dir(&dir, video, classes)
    }

    /// Opens any folder of `NNNNNN-color.png` / `-meta.mat` files.
    pub fn open_dir(dir: &Path, id: &str, classes: Option<Vec<String>>) -> Result<Self> {
        let rd = std::fs::read_dir(dir).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                DatasetError::not_found(dir, format!("video {id}"))
            } else {
                DatasetError::io(dir, e)
            }
        })?;
        let mut numbers: Vec<u32> = rd
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                e.file_name()
                    .to_str()
                    .and_then(|n| n.strip_suffix("-color.png").map(|s| s.to_string()))
            })
            .filter_map(|s| s.parse().ok())
            .collect();
        numbers.sort_unstable();
        if numbers.is_empty() {
            return Err(DatasetError::not_found(dir, "any NNNNNN-color.png frame"));
        }
        Ok(YcbVideoSequence {
            id: id.to_string(),
            dir: dir.to_path_buf(),
            numbers,
            classes,
        })
    }

    fn file(&self, number: u32, suffix: &str) -> PathBuf {
        self.dir.join(format!("{number:06}-{suffix}"))
    }
}

impl Sequence for YcbVideoSequence {
    fn id(&self) -> &str {
        &self.id
    }
    fn frame_numbers(&self) -> &[u32] {
        &self.numbers
    }
    fn frame(&self, number: u32) -> Result<Frame> {
        let color_path = self.file(number, "color.png");
        if !color_path.exists() {
            return Err(DatasetError::not_found(
                &color_path,
                format!("frame {number} of video {}", self.id),
            ));
        }
        let meta = read_meta(&self.file(number, "meta.mat"))?;
        let color = read_color(&color_path)?;
        let (w, h) = color.dimensions();
        let depth_path = self.file(number, "depth.png");
        let depth = if depth_path.exists() {
            Some(read_depth_png(&depth_path, meta.factor_depth)?)
        } else {
            None
        };
        if let Some(d) = &depth {
            if (d.width, d.height) != (w, h) {
                return Err(DatasetError::invalid(
                    &depth_path,
                    "size",
                    format!("{}×{} but colour is {w}×{h}", d.width, d.height),
                ));
            }
        }
        let label_path = self.file(number, "label.png");
        let label = if label_path.exists() {
            Some(read_label(&label_path)?)
        } else {
            None
        };
        let objects = meta
            .cls_indexes
            .iter()
            .zip(&meta.poses)
            .map(|(c, p)| FrameObject {
                class_id: *c,
                name: self.classes.as_ref().and_then(|n| n.get(*c as usize - 1).cloned()),
                t_cam_obj: *p,
            })
            .collect();
        Ok(Frame {
            video: self.id.clone(),
            frame: number,
            color,
            depth,
            label,
            intrinsics: Intrinsics::from_matrix(&meta.intrinsic_matrix, w, h),
            depth_factor: meta.factor_depth,
            objects,
            model_frame: ModelFrame::Y,
        })
    }
}

/// A BOP scene folder (`<split>/<scene:06>/` with `scene_camera.json`, optional `scene_gt.json`, `rgb/`
/// or `gray/`, `depth/`).
#[derive(Debug, Clone)]
pub struct BopSequence {
    id: String,
    dir: PathBuf,
    numbers: Vec<u32>,
    cameras: BTreeMap<u32, BopCamera>,
    gt: BTreeMap<u32, Vec<BopGt>>,
    frames_map: Option<ModelFrames>,
}

impl BopSequence {
    /// Opens scene `scene_id` of a BOP split folder. With `frames_map` (YCB's `model_frames.json`) the poses are
    /// converted from the BOP model frame B to the YCB-Video frame Y and objects get their names; without it
    /// they stay in frame B.
    pub fn open(split_dir: &Path, scene_id: u32, frames_map: Option<ModelFrames>) -> Result<Self> {
        let dir = split_dir.join(format!("{scene_id:06}"));
        let cam_path = dir.join("scene_camera.json");
        if !cam_path.is_file() {
            return Err(DatasetError::not_found(&cam_path, format!("BOP scene {scene_id}")));
        }
        let cameras = read_scene_camera(&cam_path)?;
        let gt_path = dir.join("scene_gt.json");
        let gt = if gt_path.is_file() {
            read_scene_gt(&gt_path)?
        } else {
            BTreeMap::new()
        };
        let numbers = cameras.keys().copied().collect();
        Ok(BopSequence {
            id: format!("{scene_id:06}"),
            dir,
            numbers,
            cameras,
            gt,
            frames_map,
        })
    }

    fn image(&self, sub: &str, number: u32) -> Option<PathBuf> {
        ["png", "jpg", "tif"]
            .iter()
            .map(|ext| self.dir.join(sub).join(format!("{number:06}.{ext}")))
            .find(|p| p.is_file())
    }
}

impl Sequence for BopSequence {
    fn id(&self) -> &str {
        &self.id
    }
    fn frame_numbers(&self) -> &[u32] {
        &self.numbers
    }
    fn frame(&self, number: u32) -> Result<Frame> {
        let cam = self
            .cameras
            .get(&number)
            .ok_or_else(|| DatasetError::not_found(&self.dir.join("scene_camera.json"), format!("im_id {number}")))?;
        let color_path = self
            .image("rgb", number)
            .or_else(|| self.image("gray", number))
            .ok_or_else(|| DatasetError::not_found(&self.dir.join("rgb"), format!("image {number:06}")))?;
        let color = read_color(&color_path)?;
        let (w, h) = color.dimensions();
        // metres = value × depth_scale / 1000  ⇒  factor = 1000 / depth_scale.
        let depth_factor = 1000.0 / cam.depth_scale;
        let depth = match self.image("depth", number) {
            Some(p) => Some(read_depth_png(&p, depth_factor)?),
            None => None,
        };
        let objects = self
            .gt
            .get(&number)
            .map(|list| {
                list.iter()
                    .map(|g| {
                        let known = self.frames_map.as_ref().and_then(|m| {
                            let name = m.name_of_bop_id(g.obj_id)?;
                            Some((name.to_string(), m.get(name).ok()?.c_y_bbox_center_m))
                        });
                        match known {
                            Some((name, c)) => FrameObject {
                                class_id: g.obj_id,
                                name: Some(name),
                                t_cam_obj: g.pose_y(c),
                            },
                            None => FrameObject {
                                class_id: g.obj_id,
                                name: None,
                                t_cam_obj: g.pose_b(),
                            },
                        }
                    })
                    .collect()
            })
            .unwrap_or_default();
        let model_frame = if self.frames_map.is_some() {
            ModelFrame::Y
        } else {
            ModelFrame::B
        };
        Ok(Frame {
            video: self.id.clone(),
            frame: number,
            color,
            depth,
            label: None,
            intrinsics: cam.intrinsics(w, h),
            depth_factor,
            objects,
            model_frame,
        })
    }
}
