//! `--features`, `--strides`, `--align` and `--method-json`: the method settings that `pixtrack refine`, `basin` and
//! `bench-track` share
//! (flattened into their arguments), parsed with the error naming the flag.

use anyhow::Context;

/// Alignment overrides of a single-frame study.
#[derive(clap::Args)]
pub struct TuningArgs {
    /// Query/reference features: gradient (the illumination-robust default) or rgb (raw colour, ablation).
    #[arg(long, default_value = "gradient")]
    pub features: String,
    /// Feature pyramid strides, coarse to fine, comma-separated, for both modes (e.g. 8,4,2,1 adds a coarser
    /// level, measured in results/basin_notes.md; the query region-of-interest margin grows to 12 px of the
    /// coarsest level). Default: the method's per-mode pyramid (PixTrackConfig strides / strides_rgbd).
    #[arg(long)]
    pub strides: Option<String>,
    /// Overrides of the alignment configuration as (partial) JSON, e.g. `{"passes": 3, "masks":
    /// {"silhouette_margin": 0}}`; fields left out keep their defaults.
    #[arg(long)]
    pub align: Option<String>,
    /// Overrides of the method's configuration as (partial) JSON, merged field by field last, e.g.
    /// `{"gradient": {"sigma_pre": 1.5}}` (fields of harness::pixtrack::PixTrackConfig; unknown fields refused).
    #[arg(long)]
    pub method_json: Option<String>,
    /// `--device`.
    #[command(flatten)]
    pub device: super::device::DeviceArgs,
}

impl TuningArgs {
    /// The `--features` choice.
    pub fn features(&self) -> anyhow::Result<harness::pixtrack::Features> {
        serde_json::from_value(serde_json::Value::String(self.features.clone()))
            .with_context(|| format!("--features {}: gradient or rgb", self.features))
    }
    /// The `--strides` list, if given.
    pub fn strides(&self) -> anyhow::Result<Option<Vec<u32>>> {
        self.strides.as_deref().map(parse_strides).transpose()
    }
    /// Applies `--features`, `--strides` (when given) and `--align` to `cfg`.
    pub fn apply(&self, cfg: &mut harness::pixtrack::PixTrackConfig) -> anyhow::Result<()> {
        cfg.features = self.features()?;
        if let Some(s) = self.strides()? {
            cfg.set_strides(s);
        }
        cfg.align = self.align()?;
        if let Some(j) = &self.method_json {
            *cfg = merged_config(cfg, j).with_context(|| format!("--method-json {j}"))?;
        }
        cfg.validate()
            .context("the pixtrack method's configuration (--align, --strides, --method-json)")?;
        Ok(())
    }
    /// Opens `--device` and records it in `cfg` (after [`TuningArgs::apply`]: it overrides --method-json's).
    pub fn open_device(&self, cfg: &mut harness::pixtrack::PixTrackConfig) -> anyhow::Result<super::device::Opened> {
        let opened = self.device.open()?;
        opened.record(cfg);
        Ok(opened)
    }
    /// The alignment configuration: the defaults with `--align` applied.
    pub fn align(&self) -> anyhow::Result<tracker::align::AlignConfig> {
        match &self.align {
            Some(j) => serde_json::from_str(j).with_context(|| format!("--align {j}")),
            None => Ok(Default::default()),
        }
    }
}

/// `base` with the fields of the JSON object `over` merged in (objects field by field, anything else replaced);
/// unknown fields are refused where the configuration refuses them.
pub fn merged_config(
    base: &harness::pixtrack::PixTrackConfig,
    over: &str,
) -> anyhow::Result<harness::pixtrack::PixTrackConfig> {
    fn merge(a: &mut serde_json::Value, b: &serde_json::Value) {
        match (a, b) {
            (serde_json::Value::Object(a), serde_json::Value::Object(b)) => {
                for (k, v) in b {
                    merge(a.entry(k.clone()).or_insert(serde_json::Value::Null), v);
                }
            }
            (a, b) => *a = b.clone(),
        }
    }
    let over: serde_json::Value = serde_json::from_str(over).context("not JSON")?;
    if !over.is_object() {
        anyhow::bail!("not a JSON object");
    }
    let mut v = serde_json::to_value(base)?;
    merge(&mut v, &over);
    Ok(serde_json::from_value(v)?)
}

/// A `--strides` list: comma-separated, positive, strictly decreasing (coarse to fine).
pub fn parse_strides(text: &str) -> anyhow::Result<Vec<u32>> {
    let v: Vec<u32> = text
        .split(',')
        .map(|x| x.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--strides {text}: comma-separated integers"))?;
    if v.is_empty() || v.contains(&0) || v.windows(2).any(|w| w[0] <= w[1]) {
        anyhow::bail!("--strides {text}: positive and decreasing, coarse to fine (e.g. 8,4,2,1)");
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(strides: Option<&str>) -> TuningArgs {
        TuningArgs {
            features: "gradient".into(),
            strides: strides.map(Into::into),
            align: None,
            method_json: None,
            device: super::super::device::DeviceArgs {
                device: super::super::device::DeviceArg::Cpu,
            },
        }
    }

    #[test]
    fn strides_parse_coarse_to_fine_only() {
        assert_eq!(args(Some("8,4,2,1")).strides().unwrap(), Some(vec![8, 4, 2, 1]));
        assert_eq!(args(Some("4, 2, 1")).strides().unwrap(), Some(vec![4, 2, 1]));
        for bad in ["1,2,4", "4,4,1", "4,0", "", "a,b"] {
            assert!(args(Some(bad)).strides().is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn strides_flag_sets_both_modes_and_its_absence_keeps_the_per_mode_default() {
        use harness::pixtrack::PixTrackConfig;
        use harness::run::Mode;
        let mut cfg = PixTrackConfig {
            strides_rgbd: Some(vec![8, 4, 2, 1]),
            ..Default::default()
        };
        args(None).apply(&mut cfg).unwrap();
        assert_eq!(cfg.strides_for(Mode::Rgb), &[4, 2, 1]);
        assert_eq!(cfg.strides_for(Mode::Rgbd), &[8, 4, 2, 1]);
        args(Some("2,1")).apply(&mut cfg).unwrap();
        assert_eq!(cfg.strides_for(Mode::Rgb), &[2, 1]);
        assert_eq!(cfg.strides_for(Mode::Rgbd), &[2, 1]);
    }

    #[test]
    fn method_json_merges_field_by_field_and_refuses_bad_input() {
        use harness::pixtrack::PixTrackConfig;
        let base = PixTrackConfig::default();
        let m = merged_config(&base, r#"{"velocity_factor": 0.5, "align": {"passes": 3}}"#).unwrap();
        assert_eq!(m.velocity_factor, 0.5);
        assert_eq!(m.align.passes, 3);
        assert_eq!(m.align.depth, base.align.depth, "sibling fields keep their values");
        assert_eq!(m.strides, base.strides);
        assert!(merged_config(&base, "[1]").is_err());
        assert!(merged_config(&base, "{").is_err());
        assert!(merged_config(&base, r#"{"align": {"no_such_field": 1}}"#).is_err());
        assert!(merged_config(&base, r#"{"velocity_factor": "fast"}"#).is_err());
    }
}
