//! The `vapo-synth` command line: parses it and dispatches to [`vapo_synth::commands`].

use clap::Parser;
use vapo_synth::commands::args::LimitArgs;
use vapo_synth::commands::{dispatch, Command};
use vapo_synth::util::read_limits::{set_process_policy, ReadPolicy};

#[derive(Parser)]
#[command(
    name = "vapo-synth",
    version,
    about = "Training data and labels for VAPO 6DoF pose estimation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    limits: LimitArgs,
}

#[global_allocator]
static ALLOCATOR: vapo_synth::util::capped_alloc::CappedAllocator =
    vapo_synth::util::capped_alloc::CappedAllocator;

fn main() {
    // First, while no other thread exists: it may set a variable of the process's environment.
    vapo_synth::render::gpu::adapter::quiet_headless_device_select();
    // Test hook of the hostile-input suite: cap live heap bytes.
    if let Some(cap) = std::env::var("VAPO_MAX_LIVE_BYTES")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
    {
        vapo_synth::util::capped_alloc::set_cap(cap);
    }
    let cli = Cli::parse();
    if !matches!(cli.command, Command::Serve(_)) {
        // Warnings of the library (e.g. normals recomputed) on stderr; `serve` sets up its own logs.
        tracing_subscriber::fmt()
            .with_writer(std::io::stderr)
            .with_target(false)
            .with_ansi(false)
            .with_max_level(tracing_subscriber::filter::LevelFilter::WARN)
            .init();
    }
    let limits = cli.limits.limits();
    set_process_policy(ReadPolicy {
        limits,
        confine_references: cli.command.confines_references(),
    });
    if let Err(e) = dispatch(cli.command, limits) {
        eprintln!("{}", e.report());
        std::process::exit(e.exit_code());
    }
}
