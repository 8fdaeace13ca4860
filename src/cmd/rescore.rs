//! `pixtrack rescore`: computes every metric column of a per-frame CSV again from its poses (`harness::rescore`):
//! for rows written before a column existed (PRJ, the ray split), or against another ground truth.

use anyhow::Context;
use datasets::root::YcbRoot;
use harness::metrics::PointTree;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Arguments of `pixtrack rescore`.
#[derive(clap::Args)]
pub struct Args {
    /// The per-frame CSV to re-score (.csv or .csv.gz).
    pub input: PathBuf,
    /// Where the re-scored CSV goes (.csv.gz compresses it); may be the input itself.
    #[arg(long)]
    pub out: PathBuf,
    /// A YCB-Video-format dataset root whose frames' `-meta.mat` give each frame's camera. Default: each video's
    /// camera from the YCB root's `cameras/*.json` (the frames need not exist).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// YCB root (evaluation points, cameras). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
    /// Score against a refined GT instead of the rows' own (the dataset's): the folder of `make gt-audit`
    /// (`<dir>/<video>/NNNNNN-gt.json`). A row whose frame it lacks is an error.
    #[arg(long)]
    pub gt_refined: Option<PathBuf>,
}

/// Re-scores the CSV.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    let rows = harness::records::read_records(&args.input)?;
    let frames = root.model_frames().ok();
    let mut trees: BTreeMap<String, PointTree> = BTreeMap::new();
    for r in &rows {
        if !trees.contains_key(&r.object) {
            let m = datasets::models::load_object_model(&root.models_dir(), &r.object, frames.as_ref(), 0)?;
            trees.insert(r.object.clone(), PointTree::new(&m.points));
        }
    }
    let tree = |o: &str| -> harness::Result<&PointTree> {
        trees
            .get(o)
            .ok_or_else(|| harness::HarnessError::Config(format!("no evaluation points of {o}")))
    };
    let cameras: std::cell::RefCell<BTreeMap<(String, u32), geometry::Intrinsics>> = Default::default();
    let camera = |video: &str, frame: u32| -> harness::Result<Option<geometry::Intrinsics>> {
        let key = (video.to_string(), frame);
        if let Some(k) = cameras.borrow().get(&key) {
            return Ok(Some(*k));
        }
        let k = match &args.dataset {
            Some(d) => {
                let meta = d.join("data").join(video).join(format!("{frame:06}-meta.mat"));
                let m = datasets::meta::read_meta(&meta)?;
                let km = m.intrinsic_matrix;
                geometry::Intrinsics {
                    fx: km[(0, 0)],
                    fy: km[(1, 1)],
                    cx: km[(0, 2)],
                    cy: km[(1, 2)],
                    width: 640,
                    height: 480,
                }
            }
            None => datasets::cameras::video_camera(&root.path, video)?,
        };
        cameras.borrow_mut().insert(key, k);
        Ok(Some(k))
    };
    let protocol =
        harness::run_protocol::read_protocol(&harness::provenance::run_dir_of(&args.input))?.unwrap_or_default();
    let refined = args
        .gt_refined
        .as_deref()
        .map(harness::gt_refined::RefinedGt::open)
        .transpose()?;
    let refined_gt = |r: &harness::records::FrameRecord| -> harness::Result<geometry::Pose> {
        refined
            .as_ref()
            .expect("only called with a refined GT")
            .pose(&r.video, r.frame, &r.object)
    };
    let src = harness::rescore::Sources {
        tree: &tree,
        camera: &camera,
        gt: refined
            .is_some()
            .then_some(&refined_gt as &dyn Fn(&harness::records::FrameRecord) -> harness::Result<geometry::Pose>),
        protocol,
    };
    let out = harness::rescore::rescore(&rows, &src)?;
    harness::records::write_records(&args.out, &out).with_context(|| format!("{}", args.out.display()))?;
    eprintln!("{} rows re-scored -> {}", out.len(), args.out.display());
    Ok(())
}
