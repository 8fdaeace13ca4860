//! `--device`: the software Vulkan adapter counts for `gpu`, `auto` wants hardware, and a machine without any
//! adapter gets a one-line error for `gpu`, never a panic (the Vulkan loader pointed at no driver).

use super::inspect::pixtrack;

/// `pixtrack nerf bench --no-train --device DEVICE` (opens the device, times nothing), with no Vulkan driver when
/// `no_driver`.
fn bench(device: &str, no_driver: bool) -> std::process::Output {
    let mut c = pixtrack();
    c.args(["nerf", "bench", "--no-train", "--device", device]);
    if no_driver {
        c.env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
            .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
            .env("WGPU_BACKEND", "vulkan");
    }
    c.output().unwrap()
}

#[test]
fn device_gpu_without_an_adapter_is_a_one_line_error() {
    let out = bench("gpu", true);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(
        errors[0].starts_with("error: --device gpu: no GPU adapter found"),
        "{}",
        errors[0]
    );
}

#[test]
fn device_auto_without_a_hardware_adapter_runs_on_the_cpu() {
    let out = bench("auto", true);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("device: the CPU (--device auto"), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("baked renders on: the CPU"));
}

#[test]
fn device_gpu_takes_the_software_vulkan_driver() {
    let out = bench("gpu", false);
    let err = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() && err.contains("no GPU adapter found") {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true and no GPU adapter (apt mesa-vulkan-drivers): {err}"
        );
        eprintln!("SKIP: no GPU adapter: {err}");
        return;
    }
    assert!(out.status.success(), "{err}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("baked renders on: "))
        .unwrap_or_default();
    assert!(!line.contains("the CPU"), "{stdout}");
    assert!(
        line.contains("Vulkan") || line.contains("Metal") || line.contains("Dx12"),
        "{line}"
    );
}
