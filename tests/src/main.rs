//! `n2p-test`: the real CLI with the test-only node kinds of [`n2p_tests::kinds`] added. Never
//! shipped; the integration tests and benchmarks drive it.

use std::process::ExitCode;

fn main() -> ExitCode {
    match n2p_tests::kinds::registry() {
        Ok(r) => n2p::main_with(r),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
