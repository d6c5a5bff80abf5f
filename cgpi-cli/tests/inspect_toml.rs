//! `cgpi inspect` prints the log's configuration as TOML with the names of
//! the configuration files: the printed text, read through the real reader
//! of `--config` files (`FileConfig`), is the log's configuration bit for
//! bit; and the summary's reasons are the snake-case names of the JSON forms.

use cgpi_host::engine::Engine as _;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::Command;

use cgpi_core::{
    Ablation, Adapter, Candidate, Config, EvidenceStats, Optimizer, Outcome, Protocol,
    RollbackReason, SignalVariant, SkipReason,
};
use cgpi_host::config_file::FileConfig;
use cgpi_host::engine::Recorder;
use cgpi_log::json::snake_name;

fn log_with(config: Config, name: &str) -> PathBuf {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "cgpi-inspect-{name}-{}.cgpilog",
        std::process::id()
    ));
    let mut rec = Recorder::new(
        Adapter::<8, 8, 8, 32>::new(config).unwrap(),
        Some(BufWriter::new(std::fs::File::create(&path).unwrap())),
        "inspect test",
    )
    .unwrap();
    rec.begin_episode().unwrap();
    for i in 0..12 {
        let c = [
            Candidate::movement(0.3 * i as f32, [0.25; 8], [0.5, 0.0, -0.5, 0.25]),
            Candidate::stop(-0.5, [0.0; 8], [0.75, 0.5, 0.5, 0.0]),
        ];
        rec.decide(&c).unwrap();
        let g = if i % 2 == 0 { 2.0 } else { -2.0 };
        rec.observe(&Outcome::moved(0, [g, g, g, -g])).unwrap();
    }
    drop(rec);
    path
}

/// The TOML block of `cgpi inspect`'s text: the lines after the `config`
/// line, up to the line that counts the steps.
fn inspect_toml(log: &Path) -> (String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(["inspect", log.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let block: Vec<&str> = text
        .lines()
        .skip_while(|l| *l != "config (TOML, as in a --config file):")
        .skip(1)
        .take_while(|l| !l.contains(" steps, "))
        .collect();
    assert!(!block.is_empty(), "no TOML block in\n{text}");
    (block.join("\n"), text)
}

#[test]
fn inspect_prints_toml_that_reads_back_to_the_logs_configuration() {
    let unusual = Config {
        seed: 12345,
        alpha: 1.7,
        signal: SignalVariant::GroundedEvidence,
        kappa: 0.25,
        a_max: 1.3,
        delta_a: 0.05,
        delta_kl: 0.7,
        delta_keep: 0.01,
        lambda_kl: 0.2,
        lambda_reg: 3e-4,
        warmup: 2,
        protocol: Protocol::EpisodeReset,
        evidence: EvidenceStats {
            mu: [0.1, 0.2, -0.3, 0.4],
            sigma: [1.5, 0.5, 2.5, 0.9],
            eps: 1e-4,
        },
        optimizer: Optimizer::Sgd { lr: 0.05 },
        ablation: Ablation {
            verification: true,
            candidate_kl: false,
            movement_credit: true,
            stop_credit: false,
        },
    };
    for (name, config, base) in [
        ("default", Config::default(), unusual),
        ("unusual", unusual, Config::default()),
    ] {
        let (toml, text) = inspect_toml(&log_with(config, name));
        let back = FileConfig::parse(&toml)
            .unwrap_or_else(|e| panic!("{e}\n{toml}"))
            .apply(base, 32)
            .unwrap();
        assert_eq!(
            postcard::to_allocvec(&back).unwrap(),
            postcard::to_allocvec(&config).unwrap(),
            "{toml}"
        );
        assert!(!text.contains("Config {"), "{text}");
        // Reasons: the JSON forms' snake-case names, never Rust's.
        for r in RollbackReason::ALL {
            assert!(
                text.contains(&format!(" {} ", snake_name(&r))),
                "{r:?} in\n{text}"
            );
            assert!(!text.contains(&format!("{r:?}")), "{r:?} in\n{text}");
        }
        for r in [
            SkipReason::Disabled,
            SkipReason::WeakCredit,
            SkipReason::Drifted,
        ] {
            assert!(
                text.contains(&format!(" {} ", snake_name(&r))),
                "{r:?} in\n{text}"
            );
            assert!(!text.contains(&format!("{r:?}")), "{r:?} in\n{text}");
        }
    }
}
