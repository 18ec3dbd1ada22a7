//! The `roadrec` command line. Contract: the design document (`shared/design.md`) and README.md.

use clap::Parser;
use roadrec::cli;
use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(&args) {
        Ok(output) => {
            let text = if args.json {
                format!("{}\n", serde_json::to_string_pretty(&output.json).unwrap_or_else(|_| "{}".into()))
            } else {
                output.text
            };
            // a reader that stops early (`roadrec ... | head`) closes the pipe: the output files
            // are written by now, and what it did not read is not an error of the command
            match std::io::stdout().lock().write_all(text.as_bytes()) {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                    eprintln!("error: cannot write the output: {e}");
                    ExitCode::FAILURE
                }
                _ => ExitCode::SUCCESS,
            }
        }
        Err(error) => {
            // the message goes to stderr; if that is closed too there is no one to tell
            let _ = writeln!(std::io::stderr().lock(), "error: {}", error.message);
            ExitCode::from(error.kind.code())
        }
    }
}
