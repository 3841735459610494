//! The `qexplore` command-line tool. Its contract (commands, flags, files, exit codes)
//! is `docs/cli.md`.

mod cli;

use clap::{Parser, Subcommand};

/// Active exploration with a probabilistic qualitative map.
#[derive(Debug, Parser)]
#[command(name = "qexplore", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run one closed-loop exploration in the 2D simulator (the main job).
    Explore(cli::explore::Args),
    /// Extended Double Cross utilities.
    Edc {
        #[command(subcommand)]
        cmd: cli::edc::Cmd,
    },
    /// Print or regenerate the composition table.
    ComposeTable(cli::compose::Args),
    /// Single-triplet estimation.
    Triplet {
        #[command(subcommand)]
        cmd: cli::triplet::Cmd,
    },
    /// Propagate a triplet graph (exact or greedy).
    Propagate(cli::propagate::Args),
    /// Plan a path with the PRM on a world's true obstacles.
    Plan(cli::plan::Args),
    /// Generated worlds (maze, rooms, loop, corridor, clutter, open).
    Worlds {
        #[command(subcommand)]
        cmd: cli::worlds::Cmd,
    },
    /// Write maps and data sets in other tools' formats (map_server, MRCLAM).
    Export {
        #[command(subcommand)]
        cmd: cli::export::Cmd,
    },
    /// The seed's MRCLAM table: per-triplet estimation on an MRCLAM-format data set.
    Mrclam(cli::mrclam::Args),
    /// Benchmarks and paper-table reproductions.
    Bench {
        #[command(subcommand)]
        cmd: BenchCmd,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCmd {
    /// The single-triplet experiment (full, fast, baseline).
    Triplet(cli::bench_triplet::Args),
    /// Approximate propagation methods against exact marginals.
    Propagation(cli::bench_propagation::Args),
    /// Focused-mapping measurement selection: greedy, convex bound, brute force.
    Focused(cli::bench_focused::Args),
    /// Regulated pure pursuit on reference paths.
    Pursuit(cli::bench_pursuit::Args),
    /// Timing of one next-best-view planning decision at several map sizes.
    Nbv(cli::bench_nbv::Args),
    /// Policies (nbv, frontier, random) over built-in worlds and seeds.
    Explore(cli::bench_explore::Args),
    /// Exploration cost and map quality against the number of landmarks.
    Scale(cli::bench_scale::Args),
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            let code = match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => 0,
                _ => 2,
            };
            let _ = e.print();
            std::process::exit(code);
        }
    };
    let result = match cli.command {
        Command::Explore(a) => cli::explore::run(a),
        Command::Edc { cmd } => cli::edc::run(cmd),
        Command::ComposeTable(a) => cli::compose::run(a),
        Command::Triplet { cmd } => cli::triplet::run(cmd),
        Command::Propagate(a) => cli::propagate::run(a),
        Command::Plan(a) => cli::plan::run(a),
        Command::Worlds { cmd } => cli::worlds::run(cmd),
        Command::Export { cmd } => cli::export::run(cmd),
        Command::Mrclam(a) => cli::mrclam::run(a),
        Command::Bench { cmd } => match cmd {
            BenchCmd::Triplet(a) => cli::bench_triplet::run(a),
            BenchCmd::Propagation(a) => cli::bench_propagation::run(a),
            BenchCmd::Focused(a) => cli::bench_focused::run(a),
            BenchCmd::Pursuit(a) => cli::bench_pursuit::run(a),
            BenchCmd::Nbv(a) => cli::bench_nbv::run(a),
            BenchCmd::Explore(a) => cli::bench_explore::run(a),
            BenchCmd::Scale(a) => cli::bench_scale::run(a),
        },
    };
    if let Err(e) = result {
        eprintln!("{}", e.message());
        std::process::exit(e.exit_code());
    }
}
