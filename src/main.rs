use std::process::ExitCode;

fn main() -> ExitCode {
    match n2p_kinds::builtin_registry() {
        Ok(registry) => n2p::main_with(registry),
        Err(e) => {
            eprintln!("error: the built-in node kinds are inconsistent: {e}");
            ExitCode::from(n2p::exit::ERROR)
        }
    }
}
