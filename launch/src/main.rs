//! `etiquette`: see the library's documentation.

fn main() -> std::process::ExitCode {
    etiquette_launch::main_entry()
}
