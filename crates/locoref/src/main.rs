//! `locoref`: one binary for the backbone's demo, single runs, training, evaluation,
//! replays, the reproduction plan and benchmarks.

fn main() -> std::process::ExitCode {
    locoref::cli::main()
}
