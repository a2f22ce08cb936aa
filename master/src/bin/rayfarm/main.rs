//! `rayfarm`: the command-line client. Thin: each subcommand lives in its own module.

use clap::{Parser, Subcommand};

mod bench;
mod bench_adaptive;
mod bench_frame;
mod demo;
mod errbench;
mod remote;
mod render;
mod report;
mod sim;
mod simreport;

#[derive(Parser)]
#[command(name = "rayfarm", version, about = "A render farm for office networks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene locally on all cores.
    Render(render::Args),
    /// Submit a scene to a master; prints the job id on the first line.
    Submit(remote::SubmitArgs),
    /// Jobs and nodes of a master.
    Status(remote::StatusArgs),
    /// Cancel a job.
    Cancel(remote::CancelArgs),
    /// Fetch a finished job's image.
    Fetch(remote::FetchArgs),
    /// A master and workers on loopback render the Cornell box.
    Demo(demo::Args),
    /// Where a job's time went: per-node bars, time-per-pixel and owner maps, JSON.
    Report(report::Args),
    /// Simulate a job on a modelled cluster with the real scheduler.
    Sim(sim::Args),
    /// The paper's figures from the simulator: SVG plots, report.md, report.json.
    SimReport(simreport::Args),
    /// Benchmarks that print figures.
    #[command(subcommand)]
    Bench(bench::Command),
}

fn main() -> anyhow::Result<()> {
    rayfarm_master::cli::init_logging();
    match Cli::parse().command {
        Command::Render(args) => render::run(args),
        Command::Submit(args) => remote::submit(args),
        Command::Status(args) => remote::run_status(args),
        Command::Cancel(args) => remote::cancel(args),
        Command::Fetch(args) => remote::fetch(args),
        Command::Demo(args) => demo::run(args),
        Command::Report(args) => report::run(args),
        Command::Sim(args) => sim::run(args),
        Command::SimReport(args) => simreport::run(args),
        Command::Bench(cmd) => bench::run(cmd),
    }
}
