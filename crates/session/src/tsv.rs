//! Tab-separated text as BIDS and the `--map` files write it: a header line, then rows, every cell
//! trimmed, blank lines left out. Line numbers for messages are a row's index + 2.

/// The header and rows of `text`.
pub fn parse(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = cells(lines.next().unwrap_or(""));
    let rows = lines.filter(|l| !l.trim().is_empty()).map(cells).collect();
    (header, rows)
}

fn cells(line: &str) -> Vec<String> {
    line.split('\t').map(|c| c.trim().to_owned()).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn cells_are_trimmed_and_blank_lines_skipped() {
        let (h, rows) = super::parse("a\t b \n\n1\t2\n 3 \t4\n");
        assert_eq!(h, ["a", "b"]);
        assert_eq!(rows, [["1", "2"], ["3", "4"]]);
    }
}
