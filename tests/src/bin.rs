//! The `etiquette` binary, owned by the tests package so that its
//! integration tests can find it through `CARGO_BIN_EXE_etiquette-under-test`.

fn main() -> std::process::ExitCode {
    etiquette_launch::main_entry()
}
