//! Configuration files (TOML) for `cgpi replay --config` and `cgpi bridge --config`.
//!
//! Owns: the file format, documented field by field in
//! `cgpi-host/config.example.toml`. Every field is optional and overrides a
//! base configuration (the log's, or the core's defaults); unknown fields are
//! an error, and the result is validated by the core, whose error names the
//! field. Must not touch: the meaning of the fields (`cgpi_core::config`).

use std::path::Path;

use cgpi_core::{Config, Optimizer, Protocol, SignalVariant};
use serde::Deserialize;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileConfig {
    pub seed: Option<u64>,
    pub alpha: Option<f32>,
    pub signal: Option<SignalVariant>,
    pub kappa: Option<f32>,
    pub a_max: Option<f32>,
    pub delta_a: Option<f32>,
    pub delta_kl: Option<f32>,
    pub delta_keep: Option<f32>,
    pub lambda_kl: Option<f32>,
    pub lambda_reg: Option<f32>,
    pub warmup: Option<u16>,
    pub protocol: Option<Protocol>,
    pub evidence: Option<EvidenceSection>,
    pub optimizer: Option<OptimizerSection>,
    pub ablation: Option<AblationSection>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvidenceSection {
    pub mu: Option<[f32; 4]>,
    pub sigma: Option<[f32; 4]>,
    pub eps: Option<f32>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    Sgd,
    Adam,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSection {
    pub kind: Option<OptimizerKind>,
    pub lr: Option<f32>,
    pub beta1: Option<f32>,
    pub beta2: Option<f32>,
    pub eps: Option<f32>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationSection {
    pub verification: Option<bool>,
    pub candidate_kl: Option<bool>,
    pub movement_credit: Option<bool>,
    pub stop_credit: Option<bool>,
}

impl FileConfig {
    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// Reads a file.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// `base` with every field of the file applied, validated for memory capacity `m`.
    pub fn apply(&self, base: Config, m: usize) -> Result<Config, String> {
        let mut c = base;
        macro_rules! set {
            ($($f:ident),*) => { $( if let Some(v) = self.$f { c.$f = v; } )* };
        }
        set!(
            seed, alpha, kappa, a_max, delta_a, delta_kl, delta_keep, lambda_kl, lambda_reg, warmup
        );
        if let Some(s) = self.signal {
            c.signal = s;
        }
        if let Some(p) = self.protocol {
            c.protocol = p;
        }
        if let Some(e) = &self.evidence {
            if let Some(mu) = e.mu {
                c.evidence.mu = mu;
            }
            if let Some(sigma) = e.sigma {
                c.evidence.sigma = sigma;
            }
            if let Some(eps) = e.eps {
                c.evidence.eps = eps;
            }
        }
        if let Some(o) = &self.optimizer {
            let (lr0, b10, b20, eps0) = match c.optimizer {
                Optimizer::Adam {
                    lr,
                    beta1,
                    beta2,
                    eps,
                } => (lr, beta1, beta2, eps),
                Optimizer::Sgd { lr } => (lr, 0.9, 0.999, 1e-8),
            };
            let kind = o.kind.unwrap_or(match c.optimizer {
                Optimizer::Adam { .. } => OptimizerKind::Adam,
                Optimizer::Sgd { .. } => OptimizerKind::Sgd,
            });
            let lr = o.lr.unwrap_or(lr0);
            c.optimizer = match kind {
                OptimizerKind::Sgd => {
                    if o.beta1.is_some() || o.beta2.is_some() || o.eps.is_some() {
                        return Err(
                            "optimizer: beta1, beta2 and eps belong to kind = \"adam\"".into()
                        );
                    }
                    Optimizer::Sgd { lr }
                }
                OptimizerKind::Adam => Optimizer::Adam {
                    lr,
                    beta1: o.beta1.unwrap_or(b10),
                    beta2: o.beta2.unwrap_or(b20),
                    eps: o.eps.unwrap_or(eps0),
                },
            };
        }
        if let Some(a) = &self.ablation {
            if let Some(v) = a.verification {
                c.ablation.verification = v;
            }
            if let Some(v) = a.candidate_kl {
                c.ablation.candidate_kl = v;
            }
            if let Some(v) = a.movement_credit {
                c.ablation.movement_credit = v;
            }
            if let Some(v) = a.stop_credit {
                c.ablation.stop_credit = v;
            }
        }
        c.validate(m).map_err(|e| e.to_string())?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_file_parses_to_the_defaults() {
        let text = include_str!("../config.example.toml");
        let c = FileConfig::parse(text)
            .unwrap()
            .apply(
                Config {
                    seed: 99,
                    alpha: 7.0,
                    ..Config::default()
                },
                32,
            )
            .unwrap();
        assert_eq!(c, Config::default());
    }

    #[test]
    fn errors_name_the_field() {
        let e = FileConfig::parse("kappa = 2.0")
            .unwrap()
            .apply(Config::default(), 32)
            .unwrap_err();
        assert!(e.contains("`kappa`"), "{e}");
        let e = FileConfig::parse("[optimizer]\nbeta1 = 1.0")
            .unwrap()
            .apply(Config::default(), 32)
            .unwrap_err();
        assert!(e.contains("optimizer.beta1"), "{e}");
        let e = FileConfig::parse("warmup = 40")
            .unwrap()
            .apply(Config::default(), 32)
            .unwrap_err();
        assert!(e.contains("warmup"), "{e}");
        let e = FileConfig::parse("delta_k = 1.0").unwrap_err();
        assert!(e.contains("delta_k"), "{e}");
        let e = FileConfig::parse("signal = \"cgpj\"").unwrap_err();
        assert!(e.contains("cgpj"), "{e}");
        let c = FileConfig::parse(
            "[optimizer]\nkind = \"sgd\"\nlr = 0.5\n[ablation]\nverification = false",
        )
        .unwrap();
        let c = c.apply(Config::default(), 32).unwrap();
        assert_eq!(c.optimizer, Optimizer::Sgd { lr: 0.5 });
        assert!(!c.ablation.verification);
    }
}
