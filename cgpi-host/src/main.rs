//! `cgpi`: the command line of the CGPI host tools.

use std::process::ExitCode;

use cgpi_core::profile::FirmwareAdapter;
use cgpi_core::{Config, RollbackReason, SkipReason};
use cgpi_host::synthetic::{argmax, make_step, Difficulty, Episode, Rng};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "cgpi",
    version,
    about = "Credit-Guided Policy Improvement: host tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Streams synthetic episodes through a frozen policy and through CGPI side by side.
    Demo {
        /// Number of episodes in the stream.
        #[arg(long, default_value_t = 300)]
        episodes: u32,
        /// Seed of the episode stream.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Weight of the progress-unrelated appearance feature in the backbone's logits.
        #[arg(long, default_value_t = Difficulty::default().shift)]
        shift: f32,
        /// Standard deviation of the grounded evidence noise.
        #[arg(long, default_value_t = Difficulty::default().evidence_noise)]
        noise: f32,
        /// Print every update report.
        #[arg(long)]
        verbose: bool,
    },
}

fn mix(seed: u64, a: u64, b: u64) -> u64 {
    seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
}

#[derive(Default)]
struct Tally {
    episodes: u32,
    successes: u32,
}

impl Tally {
    fn rate(&self) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            100.0 * self.successes as f64 / self.episodes as f64
        }
    }
}

fn demo(episodes: u32, seed: u64, diff: Difficulty, verbose: bool) -> Result<(), String> {
    let mut adapter = FirmwareAdapter::new(Config::default()).map_err(|e| e.to_string())?;
    let block = (episodes / 6).max(1);
    let (mut frozen_all, mut cgpi_all) = (Tally::default(), Tally::default());
    let (mut frozen_blk, mut cgpi_blk) = (Tally::default(), Tally::default());
    println!(
        "cgpi demo: {episodes} synthetic episodes, seed {seed}, shift {}, evidence noise {}",
        diff.shift, diff.evidence_noise
    );
    println!(
        "(a toy stream standing in for the navigation simulator; see cgpi-host/src/synthetic.rs)\n"
    );
    println!(
        "{:>10} | {:>9} {:>9} | {:>9} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "episodes",
        "frozen SR",
        "CGPI SR",
        "proposed",
        "retained",
        "warmup",
        "verif.",
        "cand.KL",
        "|V|"
    );
    for ep in 0..episodes {
        adapter.begin_episode();
        for method in 0..2 {
            let mut task_rng = Rng::new(mix(seed, u64::from(ep), 0));
            let mut episode = Episode::new(&mut task_rng);
            let mut t = 0u64;
            while !episode.done {
                let mut step_rng = Rng::new(mix(seed, u64::from(ep), 1 + t));
                let step = make_step(&mut step_rng, episode.distance, diff);
                let j = if method == 0 {
                    // The frozen backbone: argmax of pi0 is argmax of z0.
                    let z0: Vec<f32> = step.candidates.iter().map(|c| c.base_logit).collect();
                    argmax(&z0)
                } else {
                    let scores = adapter
                        .decide(&step.candidates)
                        .map_err(|e| e.to_string())?;
                    argmax(&scores.probs)
                };
                let outcome = episode.execute(&mut step_rng, &step, j, diff);
                if method == 1 {
                    let report = adapter.observe(&outcome).map_err(|e| e.to_string())?;
                    if verbose {
                        println!("  ep {ep:>4} step {t:>2} action {j} {report:?}");
                    }
                }
                t += 1;
            }
            let (all, blk) = if method == 0 {
                (&mut frozen_all, &mut frozen_blk)
            } else {
                (&mut cgpi_all, &mut cgpi_blk)
            };
            for tally in [all, blk] {
                tally.episodes += 1;
                tally.successes += u32::from(episode.success);
            }
        }
        if (ep + 1) % block == 0 || ep + 1 == episodes {
            let c = adapter.counters();
            println!(
                "{:>10} | {:>8.1}% {:>8.1}% | {:>9} {:>8} {:>8} {:>8} {:>8} {:>8}",
                format!("{}-{}", ep + 1 - frozen_blk.episodes + 1, ep + 1),
                frozen_blk.rate(),
                cgpi_blk.rate(),
                c.proposals,
                c.retained,
                c.rolled_back[RollbackReason::Warmup.index()],
                c.rolled_back[RollbackReason::Verification.index()],
                c.rolled_back[RollbackReason::CandidateKl.index()],
                adapter.memory().len(),
            );
            frozen_blk = Tally::default();
            cgpi_blk = Tally::default();
        }
    }
    let c = adapter.counters();
    println!(
        "\nsuccess rate over the stream: frozen {:.1}%, CGPI {:.1}%",
        frozen_all.rate(),
        cgpi_all.rate()
    );
    println!(
        "CGPI updates: {} observed, {} proposed, {} retained ({:.1}%), skipped: {} weak credit, {} drifted",
        c.observations,
        c.proposals,
        c.retained,
        if c.proposals == 0 { 0.0 } else { 100.0 * c.retained as f64 / c.proposals as f64 },
        c.skipped[SkipReason::WeakCredit.index()],
        c.skipped[SkipReason::Drifted.index()],
    );
    println!("final state digest {:016x}", adapter.digest());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo {
            episodes,
            seed,
            shift,
            noise,
            verbose,
        } => demo(
            episodes,
            seed,
            Difficulty {
                shift,
                evidence_noise: noise,
            },
            verbose,
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cgpi: {e}");
            ExitCode::from(2)
        }
    }
}
