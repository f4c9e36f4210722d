//! Grouped bar charts as SVG text and as an RGB PNG (drawn pixel by pixel, labels in the 3x5 font).

use super::font::glyph;

/// One group of bars (values in percent, 0-100).
pub struct BarGroup {
    pub label: String,
    pub values: Vec<Option<f64>>,
}

/// A grouped bar chart: one colour per series.
pub struct BarChart {
    pub title: String,
    pub series: Vec<(String, [u8; 3])>,
    pub groups: Vec<BarGroup>,
}

const BAR: usize = 14;
const GAP: usize = 16;
const LEFT: usize = 50;
const TOP: usize = 50;
const PLOT_H: usize = 260;

impl BarChart {
    fn width(&self) -> usize {
        LEFT + self.groups.len() * (self.series.len() * BAR + GAP) + 20
    }

    fn height(&self) -> usize {
        TOP + PLOT_H + 60
    }

    /// Bars as (series, x, y, w, h) in pixels.
    fn bars(&self) -> Vec<(usize, usize, usize, usize, usize)> {
        let mut out = Vec::new();
        for (g, group) in self.groups.iter().enumerate() {
            let x0 = LEFT + g * (self.series.len() * BAR + GAP) + GAP / 2;
            for (s, v) in group.values.iter().enumerate() {
                if let Some(v) = v {
                    let h = (v.clamp(0.0, 100.0) / 100.0 * PLOT_H as f64).round() as usize;
                    out.push((s, x0 + s * BAR, TOP + PLOT_H - h, BAR - 2, h));
                }
            }
        }
        out
    }

    pub fn to_svg(&self) -> String {
        let (w, h) = (self.width(), self.height());
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n<text x=\"{LEFT}\" y=\"20\" font-size=\"14\">{}</text>\n",
            xml(&self.title)
        );
        for pct in [0, 25, 50, 75, 100] {
            let y = TOP + PLOT_H - pct * PLOT_H / 100;
            s.push_str(&format!(
                "<line x1=\"{LEFT}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{pct}%</text>\n",
                w - 20,
                LEFT - 4,
                y + 4
            ));
        }
        for (si, x, y, bw, bh) in self.bars() {
            let c = self.series[si].1;
            s.push_str(&format!(
                "<rect x=\"{x}\" y=\"{y}\" width=\"{bw}\" height=\"{bh}\" fill=\"rgb({},{},{})\"/>\n",
                c[0], c[1], c[2]
            ));
        }
        for (g, group) in self.groups.iter().enumerate() {
            let x =
                LEFT + g * (self.series.len() * BAR + GAP) + GAP / 2 + self.series.len() * BAR / 2;
            s.push_str(&format!(
                "<text x=\"{x}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
                TOP + PLOT_H + 16,
                xml(&group.label)
            ));
        }
        for (i, (name, c)) in self.series.iter().enumerate() {
            let x = LEFT + i * 170;
            let y = TOP + PLOT_H + 36;
            s.push_str(&format!(
                "<rect x=\"{x}\" y=\"{y}\" width=\"10\" height=\"10\" fill=\"rgb({},{},{})\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
                c[0], c[1], c[2], x + 14, y + 9, xml(name)
            ));
        }
        s.push_str("</svg>\n");
        s
    }

    /// The chart as RGB8 pixels (width, height, data).
    pub fn to_rgb(&self) -> (u32, u32, Vec<u8>) {
        let (w, h) = (self.width(), self.height());
        let mut img = vec![255u8; w * h * 3];
        let mut rect = |x: usize, y: usize, rw: usize, rh: usize, c: [u8; 3]| {
            for yy in y..(y + rh).min(h) {
                for xx in x..(x + rw).min(w) {
                    img[(yy * w + xx) * 3..(yy * w + xx) * 3 + 3].copy_from_slice(&c);
                }
            }
        };
        for pct in [0, 25, 50, 75, 100] {
            rect(
                LEFT,
                TOP + PLOT_H - pct * PLOT_H / 100,
                w - 20 - LEFT,
                1,
                [220, 220, 220],
            );
        }
        for (si, x, y, bw, bh) in self.bars() {
            rect(x, y, bw, bh, self.series[si].1);
        }
        let mut texts: Vec<(usize, usize, String, usize)> = vec![(LEFT, 12, self.title.clone(), 2)];
        for pct in [0, 25, 50, 75, 100] {
            texts.push((
                LEFT - 30,
                TOP + PLOT_H - pct * PLOT_H / 100 - 4,
                format!("{pct}%"),
                2,
            ));
        }
        for (g, group) in self.groups.iter().enumerate() {
            let x = LEFT + g * (self.series.len() * BAR + GAP) + GAP / 2;
            texts.push((x, TOP + PLOT_H + 8, group.label.clone(), 2));
        }
        for (i, (name, c)) in self.series.iter().enumerate() {
            let x = LEFT + i * 170;
            let y = TOP + PLOT_H + 36;
            rect(x, y, 10, 10, *c);
            texts.push((x + 14, y, name.clone(), 2));
        }
        for (x, y, text, scale) in texts {
            for (k, ch) in text.chars().enumerate() {
                let g = glyph(ch);
                for (row, bits) in g.iter().enumerate() {
                    for (col, b) in bits.bytes().enumerate() {
                        if b == b'#' {
                            rect(
                                x + k * 4 * scale + col * scale,
                                y + row * scale,
                                scale,
                                scale,
                                [30, 30, 30],
                            );
                        }
                    }
                }
            }
        }
        (w as u32, h as u32, img)
    }

    /// The chart as a PNG (no time chunks).
    pub fn to_png(&self) -> Vec<u8> {
        let (w, h, data) = self.to_rgb();
        crate::util::png_frame::encode_png(w, h, png::ColorType::Rgb, png::BitDepth::Eight, &data)
    }
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
