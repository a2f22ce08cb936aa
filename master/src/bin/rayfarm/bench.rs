//! `rayfarm bench …`: benchmarks that print figures (JSON, or a table and files).

/// Benchmarks.
#[derive(clap::Subcommand)]
pub(crate) enum Command {
    /// Closest-hit rays per second on gen_mesh.py's mesh and rays.
    Rays {
        /// Mesh file written by gen_mesh.py.
        mesh: std::path::PathBuf,
        /// Ray file written by gen_mesh.py.
        rays: std::path::PathBuf,
        /// Trace threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Timed passes; the fastest is reported.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Hit file written by embree_bench.py, to report agreement with.
        #[arg(long)]
        hits: Option<std::path::PathBuf>,
    },
    /// Adaptive against uniform sampling for the same wall time (relMSE vs Tungsten).
    Adaptive(crate::bench_adaptive::Args),
    /// A scene's error against a reference at several sample counts (locally or on the
    /// farm), beside its self-estimated error: a table, error.csv and a log–log error.svg.
    Error(crate::errbench::Args),
    /// One large frame (8K by default) on a loopback farm of worker processes: the
    /// master's peak memory, and the fetched EXR against a local render, bit for bit.
    Frame(crate::bench_frame::Args),
}

pub(crate) fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Rays {
            mesh,
            rays,
            threads,
            repeats,
            hits,
        } => {
            let opts = rayfarm_core::raybench::Options {
                mesh,
                rays,
                threads,
                repeats,
                hits,
            };
            let report = rayfarm_core::raybench::run(&opts)?;
            println!("{}", serde_json::to_string(&report)?);
            Ok(())
        }
        Command::Adaptive(args) => crate::bench_adaptive::run(args),
        Command::Error(args) => crate::errbench::run(args),
        Command::Frame(args) => crate::bench_frame::run(args),
    }
}
