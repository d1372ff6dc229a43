//! `ballista`: the command-line front end of the Ballista motion stack.

use clap::{Parser, Subcommand};

/// Vision-guided picking and throwing for industrial arms.
#[derive(Parser)]
#[command(name = "ballista", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    #[command(flatten)]
    Motion(ballista_host::cli::motion::MotionCommand),
    #[command(flatten)]
    Link(ballista_host::cli::link::LinkCommand),
    #[command(flatten)]
    Vision(ballista_vision::cli::VisionCommand),
    #[command(flatten)]
    Learn(ballista_learn::cli::LearnCommand),
}

fn main() -> std::process::ExitCode {
    // Standard output that cannot be written (a full disk, a reader that
    // went away) makes `println!` panic. That is an I/O error of the run,
    // not a bug: it is reported as one, without a backtrace.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default_hook(info);
        }
    }));
    match std::panic::catch_unwind(run) {
        Ok(code) => code,
        Err(payload) => match stdout_failure(payload.as_ref()) {
            // The reader has what it wanted (`ballista plan … | head`):
            // end as a Unix tool killed by SIGPIPE would.
            Some(m) if m.contains("Broken pipe") => std::process::ExitCode::from(141),
            Some(m) => {
                eprintln!("error: {m}");
                std::process::ExitCode::FAILURE
            }
            None => std::panic::resume_unwind(payload),
        },
    }
}

fn run() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Motion(c) => c.run(),
        Command::Link(c) => c.run(),
        Command::Vision(c) => c.run(),
        Command::Learn(c) => c.run(),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", chain_message(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The message of the standard library's panic on a failed write to
/// standard output, if `payload` is one.
fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
    let text = payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())?;
    text.starts_with("failed printing to stdout")
        .then_some(text)
}

/// The error and its causes, `outer: inner: …`, leaving out a cause whose
/// message the text before it already ends with (typed errors of the
/// libraries often quote their source, e.g. `path: No such file`).
fn chain_message(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let m = cause.to_string();
        if text.ends_with(&m) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&m);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::chain_message;

    #[test]
    fn a_cause_quoted_by_the_error_above_it_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let typed = ballista_vision::error::VisionError::io("cam.json", io);
        let e = anyhow::Error::new(typed).context("reading the camera");
        assert_eq!(
            chain_message(&e),
            "reading the camera: cam.json: No such file"
        );
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(chain_message(&plain), "outer: inner");
    }
}
