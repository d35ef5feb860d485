use clap::Parser;
use crusher_cycle::config::{Cli, Command};
use crusher_cycle::{cli, server};

fn main() {
    let args = Cli::parse();
    match args.command {
        Some(Command::Run(run)) => std::process::exit(cli::run(&run)),
        Some(Command::Sweep(sweep)) => std::process::exit(cli::sweep(&sweep)),
        Some(Command::Serve(serve)) => server::main(serve),
        None => server::main(args.serve),
    }
}
