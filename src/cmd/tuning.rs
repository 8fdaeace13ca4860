//! `--features` and `--align`: the alignment settings that `pixtrack refine` and `pixtrack basin` share
//! (flattened into both commands' arguments), parsed with the error naming the flag.

use anyhow::Context;

/// Alignment overrides of a single-frame study.
#[derive(clap::Args)]
pub struct TuningArgs {
    /// Query/reference features: gradient (the illumination-robust default) or rgb (raw colour, ablation).
    #[arg(long, default_value = "gradient")]
    pub features: String,
    /// Feature pyramid strides, coarse to fine, comma-separated (e.g. 8,4,2,1 adds a coarser level, measured in
    /// results/basin_notes.md; the query region-of-interest margin grows to 12 px of the coarsest level).
    #[arg(long, default_value = "4,2,1")]
    pub strides: String,
    /// Overrides of the alignment configuration as (partial) JSON, e.g. `{"passes": 3, "masks":
    /// {"silhouette_margin": 0}}`; fields left out keep their defaults.
    #[arg(long)]
    pub align: Option<String>,
}

impl TuningArgs {
    /// The `--features` choice.
    pub fn features(&self) -> anyhow::Result<harness::pixtrack::Features> {
        serde_json::from_value(serde_json::Value::String(self.features.clone()))
            .with_context(|| format!("--features {}: gradient or rgb", self.features))
    }
    /// The `--strides` list: positive, strictly decreasing (coarse to fine).
    pub fn strides(&self) -> anyhow::Result<Vec<u32>> {
        let v: Vec<u32> = self
            .strides
            .split(',')
            .map(|x| x.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("--strides {}: comma-separated integers", self.strides))?;
        if v.is_empty() || v.contains(&0) || v.windows(2).any(|w| w[0] <= w[1]) {
            anyhow::bail!(
                "--strides {}: positive and decreasing, coarse to fine (e.g. 8,4,2,1)",
                self.strides
            );
        }
        Ok(v)
    }
    /// The alignment configuration: the defaults with `--align` applied.
    pub fn align(&self) -> anyhow::Result<tracker::align::AlignConfig> {
        match &self.align {
            Some(j) => serde_json::from_str(j).with_context(|| format!("--align {j}")),
            None => Ok(Default::default()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(strides: &str) -> TuningArgs {
        TuningArgs {
            features: "gradient".into(),
            strides: strides.into(),
            align: None,
        }
    }

    #[test]
    fn strides_parse_coarse_to_fine_only() {
        assert_eq!(args("8,4,2,1").strides().unwrap(), vec![8, 4, 2, 1]);
        assert_eq!(args("4, 2, 1").strides().unwrap(), vec![4, 2, 1]);
        for bad in ["1,2,4", "4,4,1", "4,0", "", "a,b"] {
            assert!(args(bad).strides().is_err(), "{bad:?} accepted");
        }
    }
}
