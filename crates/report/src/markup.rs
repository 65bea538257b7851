//! HTML built by hand, safely: [`escape_html`] for text, [`Html`] for a page under
//! construction (text always escaped, markup only from this crate's own code).

/// Escapes text for HTML element content and quoted attribute values: `&`, `<`, `>`, `"` and
/// `'` become character references. Every string of a certificate goes through it.
pub fn escape_html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A page under construction: [`Html::text`] escapes, [`Html::raw`] is for this module's own
/// markup only.
#[derive(Default)]
pub(crate) struct Html(pub(crate) String);

impl Html {
    pub(crate) fn raw(&mut self, markup: &str) {
        self.0.push_str(markup);
    }

    pub(crate) fn text(&mut self, text: &str) {
        self.0.push_str(&escape_html(text));
    }

    pub(crate) fn cell(&mut self, text: &str) {
        self.raw("<td>");
        self.text(text);
        self.raw("</td>");
    }

    pub(crate) fn num(&mut self, text: &str) {
        self.raw("<td class=\"num\">");
        self.text(text);
        self.raw("</td>");
    }

    pub(crate) fn kv(&mut self, key: &str, value: &str) {
        self.raw("<tr><th>");
        self.text(key);
        self.raw("</th>");
        self.cell(value);
        self.raw("</tr>\n");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escape_neutralises_markup() {
        assert_eq!(
            escape_html("<script>alert('x') & \"y\"</script>"),
            "&lt;script&gt;alert(&#39;x&#39;) &amp; &quot;y&quot;&lt;/script&gt;"
        );
        assert_eq!(escape_html("plain µg ±"), "plain µg ±");
    }
}
