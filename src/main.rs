use clap::Parser;

fn main() {
    let cli = snowfall::cli::Cli::parse();
    if let Err(e) = snowfall::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
