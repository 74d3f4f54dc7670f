//! CSV per RFC 4180 for the run's `.csv` files, through the `csv` crate: a field that holds a
//! comma, a quote or a line break is quoted, with its quotes doubled. The names in headers are
//! the ones setup sanitized ([`rt_core::supervisor::sanitize_name`]), the same in every file.
//!
//! # Real-time
//! Used before and after the run and on the logger thread, never on the RT thread.

/// One CSV line of `fields`, quoted where needed, ending in `\n`.
///
/// ```
/// assert_eq!(rt_runner::logs::csvfmt::line(["step", "A[1,2]", "say \"hi\""]), "step,\"A[1,2]\",\"say \"\"hi\"\"\"\n");
/// ```
pub fn line<I>(fields: I) -> String
where
    I: IntoIterator,
    I::Item: AsRef<[u8]>,
{
    rt_columnar::csv_line(fields)
}

/// The fields of one CSV line (a header read back), quotes removed.
pub fn fields(line: &str) -> Vec<String> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(line.as_bytes());
    match r.records().next() {
        Some(Ok(rec)) => rec.iter().map(str::to_string).collect(),
        _ => vec![String::new()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_only_where_needed_and_reads_back() {
        let names = ["step", "true_pos", "A[1,2]", "a \"b\"", "plain"];
        let l = line(names);
        assert_eq!(l, "step,true_pos,\"A[1,2]\",\"a \"\"b\"\"\",plain\n");
        assert_eq!(fields(l.trim_end()), names);
    }
}
