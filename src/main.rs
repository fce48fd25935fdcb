use clap::Parser;

fn main() {
    let cli = snowfall::cli::Cli::parse();
    match snowfall::cli::run(cli) {
        Ok(0) => {}
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
