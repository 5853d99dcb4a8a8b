//! Error against time charts (SVG, log–log), one line per method.

use plotters::prelude::*;

/// One method's measurements: (total seconds, error) at each sample count, with the
/// sample counts to label the points.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub spp: Vec<u32>,
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// Ticks of a log axis: 1, 2 and 5 times the powers of ten in [lo, hi], or every digit
/// times them where that gives fewer than four (a flat FLIP curve spans less than a
/// decade, and plotters' own log ticks then label none of it).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let within = |mantissas: &[f64]| -> Vec<f64> {
        let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (k0..=k1)
            .flat_map(|k| mantissas.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let coarse = within(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 4 {
        coarse
    } else {
        within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    }
}

/// A tick label with two significant digits: 0.00042, 0.0031, 0.25, 3.1, 120.
fn tick(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return format!("{v}");
    }
    let digits = (1 - v.log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// The chart as SVG text. Points with a non-positive or non-finite value are left out
/// (a log axis cannot show them).
pub fn error_against_time_svg(title: &str, y_label: &str, series: &[Series]) -> String {
    let shown = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0;
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied().filter(shown))
        .collect();
    let range = |f: fn(&(f64, f64)) -> f64| {
        let lo = all.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = all.iter().map(f).fold(0.0, f64::max);
        if lo.is_finite() && hi > lo {
            (lo / 1.5, hi * 1.5)
        } else {
            (1e-3, 1.0)
        }
    };
    let (x, y) = (range(|p| p.0), range(|p| p.1));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 480)).into_drawing_area();
        root.fill(&WHITE).expect("drawing on a string");
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(
                (x.0..x.1).log_scale().with_key_points(log_ticks(x.0, x.1)),
                (y.0..y.1).log_scale().with_key_points(log_ticks(y.0, y.1)),
            )
            .expect("a valid chart");
        chart
            .configure_mesh()
            .x_desc("total time (s): trace + noise removal + filter")
            .y_desc(y_label)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .expect("drawing the mesh");
        for (i, s) in series.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let points: Vec<(f64, f64)> = s.points.iter().copied().filter(shown).collect();
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                .expect("drawing a line")
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .expect("drawing points");
            // Each point's sample count beside it, in the series' colour.
            let labelled = s.points.iter().zip(&s.spp).filter(|(p, _)| shown(p));
            chart
                .draw_series(labelled.map(|(&p, spp)| {
                    Text::new(
                        format!("{spp}"),
                        p,
                        ("sans-serif", 10).into_font().color(&colour),
                    )
                }))
                .expect("drawing the spp labels");
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .expect("drawing the legend");
        root.present().expect("finishing the SVG");
    }
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chart_is_an_svg_with_every_label() {
        let series = vec![
            Series {
                label: "path tracing".into(),
                points: vec![(0.1, 0.5), (0.2, 0.25), (0.4, 0.125)],
                spp: vec![1, 2, 4],
            },
            Series {
                label: "Poisson".into(),
                points: vec![(0.3, 0.05), (0.5, 0.0), (0.7, 0.02)],
                spp: vec![1, 2, 4],
            },
        ];
        let svg = error_against_time_svg("cornell", "relMSE", &series);
        assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
        for text in ["cornell", "relMSE", "path tracing", "Poisson", "total time"] {
            assert!(svg.contains(text), "{text}");
        }
        // Every shown point carries its spp (the 0 error of Poisson at 2 spp is not shown).
        let text = |t: &str| svg.matches(&format!("\n{t}\n</text>")).count();
        assert_eq!(text("4"), 2);
        assert_eq!(text("2"), 1);
    }

    /// A flat curve (a narrow log range) still gets several distinct tick labels.
    #[test]
    fn a_narrow_range_has_several_readable_ticks() {
        let series = vec![Series {
            label: "FLIP".into(),
            points: vec![(0.1, 0.06), (0.2, 0.055), (0.4, 0.05)],
            spp: vec![1, 2, 4],
        }];
        let svg = error_against_time_svg("water", "FLIP", &series);
        let ticks: Vec<&str> = ["0.030", "0.040", "0.050", "0.060", "0.070", "0.080"]
            .into_iter()
            .filter(|t| svg.contains(&format!("\n{t}\n</text>")))
            .collect();
        assert!(ticks.len() >= 3, "{ticks:?}");
        assert_eq!(tick(0.00042), "0.00042");
        assert_eq!(tick(3.26), "3.3");
    }
}
