//! `pixtrack eval --overlay` and `pixtrack overlay`'s animation forms on the real clip 0001: one GIF per track,
//! every frame in order, the GT contour drawn; one-line errors for what cannot be animated.

use crate::inspect::{pixtrack, ycb_root};
use std::path::Path;

/// The frames of a GIF as RGBA canvases (each frame drawn over the previous, as a viewer shows them).
fn gif_frames(path: &Path) -> (u32, u32, Vec<Vec<u8>>) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (dec.width() as u32, dec.height() as u32);
    let mut canvas = vec![0u8; (w * h * 4) as usize];
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!((f.width as u32, f.height as u32), (w, h), "full-size frames");
        for (i, px) in f.buffer.chunks_exact(4).enumerate() {
            if px[3] != 0 {
                canvas[i * 4..i * 4 + 4].copy_from_slice(px);
            }
        }
        frames.push(canvas.clone());
    }
    (w, h, frames)
}

fn green(canvas: &[u8]) -> usize {
    canvas
        .chunks_exact(4)
        .filter(|p| p[..3] == harness::overlay::GT_COLOR)
        .count()
}

#[test]
fn eval_overlay_writes_one_animation_per_track_and_overlay_animates_one() {
    let Some(root) = ycb_root() else { return };
    let r = root.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let out = pixtrack()
        .args(["eval", "--method", "hold", "--dataset", r, "--ycb-root", r])
        .args([
            "--objects",
            "006_mustard_bottle,004_sugar_box",
            "--videos",
            "0001",
            "--frames",
            "1:4",
        ])
        .args(["--mode", "rgbd", "--reloc", "none", "--overlay", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for obj in ["006_mustard_bottle", "004_sugar_box"] {
        let gif = run.join(format!("overlays/0001_{obj}_rgbd.gif"));
        let (w, h, frames) = gif_frames(&gif);
        assert_eq!(frames.len(), 4, "{}", gif.display());
        // the object's region, scaled to at most 240 px, with the caption under it
        assert!(w <= 240 && h > 60 && h <= 240 + 80, "{w}x{h}");
        assert!(frames.iter().all(|f| green(f) > 100), "the GT contour in every frame");
        // hold keeps frame 1's pose while the camera moves: the pictures change
        assert_ne!(frames[0], frames[3]);
    }
    // the whole-track form of one track, from the run's CSV
    let csv = run.join("frames.csv");
    let one = dir.path().join("one.gif");
    let overlay = |extra: &[&str], out: &Path| {
        pixtrack()
            .args(["overlay", "--ycb-root", r, "--dataset", r, "--run-csv"])
            .arg(&csv)
            .args(extra)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let o = overlay(&["--video", "0001", "--object", "006_mustard_bottle"], &one);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(gif_frames(&one).2.len(), 4);
    // two tracks match without --object: a one-line error naming them and --tracks
    let o = overlay(&["--video", "0001"], &one);
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && msg.contains("2 tracks") && msg.contains("--tracks"),
        "{msg}"
    );
    assert_eq!(msg.trim().lines().count(), 1, "{msg}");
    // a still's format for an animation
    let o = overlay(&["--object", "004_sugar_box"], &dir.path().join("x.png"));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && msg.contains(".gif or .mp4"), "{msg}");
    if !harness::track_video::ffmpeg_available() {
        let o = overlay(&["--object", "004_sugar_box"], &dir.path().join("x.mp4"));
        let msg = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && msg.contains("ffmpeg"), "{msg}");
    }
}
