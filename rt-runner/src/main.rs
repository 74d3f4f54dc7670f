//! The `rt-runner` binary.
#![forbid(unsafe_code)]

use rt_runner::exit::{Exit, ExitCode};
use rt_runner::gems::{self, GemsCommand};

fn main() {
    let argv: Vec<String> = std::env::args().collect();
    let result = dispatch(&argv);
    match result {
        Ok(text) => {
            print!("{text}");
        }
        Err(e) => {
            if e.code == ExitCode::Ok {
                print!("{}", e.message);
            } else {
                eprintln!("rt-runner: {}", e.message.trim_end());
            }
            std::process::exit(e.code.status());
        }
    }
}

fn dispatch(argv: &[String]) -> Result<String, Exit> {
    let args = &argv[1..];
    match args.first().map(String::as_str) {
        Some("-h") | Some("-?") | Some("-r") | Some("-t") => match gems::parse(args)? {
            GemsCommand::Help => Ok(gems::USAGE.to_string()),
            GemsCommand::Run { paths, steps } => {
                gems::run(&paths, steps, argv, std::path::Path::new("."))
            }
            GemsCommand::TestAll { .. } | GemsCommand::TestOne { .. } => Err(Exit::new(
                ExitCode::Usage,
                "the connection test is not built yet",
            )),
        },
        _ => Err(Exit::new(ExitCode::Usage, gems::USAGE)),
    }
}
