fn main() -> anyhow::Result<()> {
    idrag_cli::main()
}
