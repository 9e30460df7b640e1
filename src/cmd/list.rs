//! `mxt list [--division NAME]` and `mxt divisions`.

#[derive(clap::Args)]
pub struct ListArgs {
    /// Only the environments of this division.
    #[arg(long)]
    pub division: Option<String>,
}

pub fn run_list(_args: ListArgs) -> anyhow::Result<()> {
    anyhow::bail!("list: not implemented yet")
}

pub fn run_divisions() -> anyhow::Result<()> {
    anyhow::bail!("divisions: not implemented yet")
}
