//! `mxt list [--division NAME]` and `mxt divisions`.

use std::io::Write;

use mxt_compiler::catalogue::Catalogue;

#[derive(clap::Args)]
pub struct ListArgs {
    /// Only the environments of this division (`mxt divisions` lists them).
    #[arg(long)]
    pub division: Option<String>,
}

/// Prints environment names, one per line: the whole catalogue in catalogue
/// order, or one division in its own order.
pub fn run_list(args: ListArgs) -> anyhow::Result<()> {
    let catalogue = Catalogue::load()?;
    let names = match &args.division {
        Some(d) => catalogue.division(d)?,
        None => catalogue.names(),
    };
    print_lines(names)
}

/// Prints the division names, one per line, in the catalogue's order.
pub fn run_divisions() -> anyhow::Result<()> {
    print_lines(Catalogue::load()?.division_names())
}

fn print_lines<'a>(lines: impl IntoIterator<Item = &'a str>) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    write_lines(&mut std::io::BufWriter::new(stdout.lock()), lines)
}

fn write_lines<'a>(out: &mut impl Write, lines: impl IntoIterator<Item = &'a str>) -> anyhow::Result<()> {
    for l in lines {
        // A closed pipe (`mxt list | head`) ends the listing quietly.
        if let Err(e) = writeln!(out, "{l}") {
            return if e.kind() == std::io::ErrorKind::BrokenPipe { Ok(()) } else { Err(e.into()) };
        }
    }
    match out.flush() {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listing(lines: Vec<&str>) -> String {
        let mut buf = Vec::new();
        write_lines(&mut buf, lines).unwrap();
        String::from_utf8(buf).unwrap()
    }

    #[test]
    fn one_name_per_line_in_catalogue_order() {
        let cat = Catalogue::load().unwrap();
        let all = listing(cat.names());
        assert_eq!(all.lines().count(), cat.names().len());
        assert_eq!(all.lines().next(), Some("ant_reach_2"));
        let test = listing(cat.division("morph_test").unwrap());
        assert_eq!(test.lines().count(), 12);
        assert!(test.lines().all(|l| all.lines().any(|a| a == l)));
        assert!(listing(cat.division_names()).lines().any(|l| l == "unimal_60"));
        let err = cat.division("no_such_division").unwrap_err().to_string();
        assert!(err.contains("unknown division 'no_such_division'") && err.contains("morph_train"), "{err}");
    }
}
