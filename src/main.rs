use clap::Parser;

fn main() {
    let cli = match snowfall::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind as K;
            // --help and --version print as usual (exit 0).
            if matches!(
                e.kind(),
                K::DisplayHelp | K::DisplayVersion | K::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit()
            }
            // Every other parser error: one line, exit 2 (bad input).
            eprintln!("error: {}", snowfall::cli::usage_error(&e));
            std::process::exit(2);
        }
    };
    match snowfall::cli::run(cli) {
        Ok(0) => {}
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
