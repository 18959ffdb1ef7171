pub fn run(_: &std::path::Path, _: &std::path::Path) -> super::CliResult {
    Err("todo".into())
}
