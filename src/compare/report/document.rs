//! The report as blocks (headings, paragraphs, tables, figures, lists), written once and
//! rendered twice: Markdown for `report.md`, one self-contained HTML page for `report.html`
//! (figures inline, no network), so the two never say different things.
//!
//! Text in blocks may use two inline marks, `code` and **bold**; everything else is literal.

use std::fmt::Write as _;

/// One block of the report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// A heading: level (1 = the title) and text.
    Heading(u8, String),
    /// A paragraph.
    Para(String),
    /// A table: header cells and rows.
    Table(Vec<String>, Vec<Vec<String>>),
    /// A bulleted list.
    List(Vec<String>),
    /// A figure: the chart's file name (SVG; a PNG copy beside it), its number and caption.
    Figure {
        /// Chart file name.
        file: String,
        /// Figure number, from 1.
        number: usize,
        /// Caption.
        caption: String,
    },
}

/// A report: its blocks in order, the first a level-1 heading.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Document {
    /// The blocks.
    pub blocks: Vec<Block>,
}

/// `s` with HTML's special characters escaped.
fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `s` with the inline marks turned into HTML (`code`, **bold**), the rest escaped.
fn inline_html(s: &str) -> String {
    let mut out = String::new();
    for (k, part) in s.split('`').enumerate() {
        if k % 2 == 1 {
            let _ = write!(out, "<code>{}</code>", escape_html(part));
            continue;
        }
        for (j, piece) in part.split("**").enumerate() {
            if j % 2 == 1 {
                let _ = write!(out, "<strong>{}</strong>", escape_html(piece));
            } else {
                out.push_str(&escape_html(piece));
            }
        }
    }
    out
}

/// A Markdown table cell: pipes escaped (a note like `|x - x_ref|` would split the row).
fn cell_md(s: &str) -> String {
    s.replace('|', "\\|")
}

impl Document {
    /// Adds a block.
    pub fn push(&mut self, block: Block) {
        self.blocks.push(block);
    }

    /// The Markdown text.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        for block in &self.blocks {
            match block {
                Block::Heading(level, text) => {
                    let _ = writeln!(md, "{} {text}\n", "#".repeat(*level as usize));
                }
                Block::Para(text) => {
                    let _ = writeln!(md, "{text}\n");
                }
                Block::Table(head, rows) => {
                    let line = |cells: &[String]| {
                        format!(
                            "| {} |",
                            cells
                                .iter()
                                .map(|c| cell_md(c))
                                .collect::<Vec<_>>()
                                .join(" | ")
                        )
                    };
                    let _ = writeln!(md, "{}", line(head));
                    let _ = writeln!(md, "|{}", "---|".repeat(head.len()));
                    for row in rows {
                        let _ = writeln!(md, "{}", line(row));
                    }
                    md.push('\n');
                }
                Block::List(items) => {
                    for item in items {
                        let _ = writeln!(md, "- {item}");
                    }
                    md.push('\n');
                }
                Block::Figure {
                    file,
                    number,
                    caption,
                } => {
                    let png = file.replace(".svg", ".png");
                    let _ = writeln!(
                        md,
                        "![Figure {number}]({file})\n\n**Figure {number}.** {caption} (Also as [PNG]({png}).)\n"
                    );
                }
            }
        }
        md
    }

    /// The HTML page: `charts` (file name, SVG text) inlined where the figures stand, the
    /// style sheet inline, nothing fetched from anywhere.
    pub fn html(&self, charts: &[(String, String)]) -> String {
        let title = self
            .blocks
            .iter()
            .find_map(|b| match b {
                Block::Heading(1, t) => Some(t.clone()),
                _ => None,
            })
            .unwrap_or_default();
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{}</title>\n<style>\n{STYLE}</style>\n</head>\n<body>\n",
            escape_html(&title.replace('`', ""))
        );
        for block in &self.blocks {
            match block {
                Block::Heading(level, text) => {
                    let _ = writeln!(h, "<h{level}>{}</h{level}>", inline_html(text));
                }
                Block::Para(text) => {
                    let _ = writeln!(h, "<p>{}</p>", inline_html(text));
                }
                Block::Table(head, rows) => {
                    h.push_str("<table>\n<thead><tr>");
                    for c in head {
                        let _ = write!(h, "<th>{}</th>", inline_html(c));
                    }
                    h.push_str("</tr></thead>\n<tbody>\n");
                    // One row a line: the golden test masks timing line by line.
                    for row in rows {
                        h.push_str("<tr>");
                        for c in row {
                            let _ = write!(h, "<td>{}</td>", inline_html(c));
                        }
                        h.push_str("</tr>\n");
                    }
                    h.push_str("</tbody>\n</table>\n");
                }
                Block::List(items) => {
                    h.push_str("<ul>\n");
                    for item in items {
                        let _ = writeln!(h, "<li>{}</li>", inline_html(item));
                    }
                    h.push_str("</ul>\n");
                }
                Block::Figure {
                    file,
                    number,
                    caption,
                } => {
                    let svg = charts
                        .iter()
                        .find(|(f, _)| f == file)
                        .map_or("", |(_, s)| s.as_str());
                    let _ = writeln!(
                        h,
                        "<figure id=\"figure-{number}\">\n{}\n<figcaption><strong>Figure {number}.</strong> {} (Also as <a href=\"{}\">SVG</a> and <a href=\"{}\">PNG</a>.)</figcaption>\n</figure>",
                        svg.trim_end(),
                        inline_html(caption),
                        escape_html(file),
                        escape_html(&file.replace(".svg", ".png"))
                    );
                }
            }
        }
        h.push_str("</body>\n</html>\n");
        h
    }
}

/// The page's style sheet: readable widths, ruled tables, figures scaled to the page.
const STYLE: &str = "body { font-family: 'DejaVu Sans', Helvetica, Arial, sans-serif; max-width: 62rem; margin: 1.5rem auto; padding: 0 1rem; line-height: 1.45; color: #111; background: #fff; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; font-size: 0.9rem; }
th, td { border: 1px solid #999; padding: 0.2rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #eee; }
code { font-family: 'DejaVu Sans Mono', monospace; font-size: 0.9em; }
figure { margin: 1rem 0 1.5rem; }
figure svg { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9rem; margin-top: 0.3rem; }
";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_and_escapes() {
        assert_eq!(
            inline_html("`a<b` and **c & d**, |x|"),
            "<code>a&lt;b</code> and <strong>c &amp; d</strong>, |x|"
        );
        assert_eq!(cell_md("mean |x - x_ref|"), "mean \\|x - x_ref\\|");
    }

    #[test]
    fn figures_are_inline_in_html_and_linked_in_markdown() {
        let doc = Document {
            blocks: vec![
                Block::Heading(1, "t".into()),
                Block::Figure {
                    file: "a.svg".into(),
                    number: 1,
                    caption: "c".into(),
                },
            ],
        };
        let html = doc.html(&[("a.svg".into(), "<svg>drawn</svg>\n".into())]);
        assert!(html.contains("<svg>drawn</svg>"), "{html}");
        assert!(doc.markdown().contains("![Figure 1](a.svg)"));
    }
}
