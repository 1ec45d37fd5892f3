//! `balance`: the one binary of the bench. `balance launch` starts and supervises a process
//! graph; every role is also a subcommand so a user can start one by hand.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    balance_ipc::quiet_iceoryx_logs();
    let cli = balance_cli::Cli::parse();
    match balance_cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            balance_ipc::note!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
