//! The `roadrec` command line. Contract: the design document (`shared/design.md`) and README.md.

use clap::Parser;
use roadrec::cli;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(&args) {
        Ok(output) => {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&output.json).unwrap_or_else(|_| "{}".into()));
            } else {
                print!("{}", output.text);
            }
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("error: {}", error.message);
            ExitCode::from(error.kind.code())
        }
    }
}
