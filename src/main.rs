//! The `gridpoll` binary: clap front end over the library (see `cli.rs`).

use clap::Parser;

fn main() {
    let cli = gridpoll::cli::Cli::parse();
    if let Err(f) = gridpoll::cli::run(cli) {
        eprintln!("{}", f.message);
        std::process::exit(f.code);
    }
}
