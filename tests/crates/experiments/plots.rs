//! Figures come out as real PNG images of the requested size, and SVG files; the plotting
//! helpers under them (thinning, line figures, file names, measured velocities).

use stc_experiments::plot::{
    slug, thin, traced_plot_data, write_figures, write_lines_png, FigureOptions, LineData, FIGURES, SERIES,
};

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 33, "too short for a PNG");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

#[test]
fn every_figure_is_a_non_blank_png_of_the_requested_size_and_an_svg() {
    let dir = tempfile::tempdir().unwrap();
    let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
    let data = traced_plot_data(&spec).unwrap();
    let cont = stc_core::preset("paper-experiment")
        .unwrap()
        .with_trigger("continuous")
        .unwrap()
        .compile()
        .unwrap();
    let baseline = traced_plot_data(&cont).unwrap();
    for (w, h) in [(1024, 768), (640, 480)] {
        let opts = FigureOptions {
            width: w,
            height: h,
            png: true,
            svg: true,
        };
        let stem = format!("exp-{w}");
        let files = write_figures(dir.path(), &stem, &data, Some(&baseline), &opts).unwrap();
        assert_eq!(files.len(), 2 * FIGURES.len());
        for name in FIGURES {
            let png = std::fs::read(dir.path().join(format!("{stem}-{name}.png"))).unwrap();
            assert_eq!(png_size(&png), (w, h), "{name}");
            let img = image::load_from_memory(&png).unwrap().to_rgb8();
            assert_eq!(img.dimensions(), (w, h));
            let ink = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
            let share = ink as f64 / (w * h) as f64;
            assert!(
                share > 0.01 && share < 0.6,
                "{name}: {share:.3} of the pixels drawn"
            );
            // Text is drawn: the title's dark pixels sit in the top band.
            let dark_top = (0..h / 12)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 100))
                .count();
            assert!(dark_top > 200, "{name}: no title text ({dark_top} dark pixels)");
            let svg = std::fs::read_to_string(dir.path().join(format!("{stem}-{name}.svg"))).unwrap();
            assert!(svg.contains("<svg") && svg.contains("</svg>"), "{name}");
            assert!(svg.len() < 2_000_000, "{name}: SVG of {} bytes", svg.len());
        }
    }
}

#[test]
fn figures_of_a_continuous_run_need_no_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let spec = stc_core::preset("paper-reach")
        .unwrap()
        .with_trigger("continuous")
        .unwrap()
        .compile()
        .unwrap();
    let data = traced_plot_data(&spec).unwrap();
    let opts = FigureOptions {
        svg: false,
        ..FigureOptions::default()
    };
    let files = write_figures(dir.path(), "c", &data, None, &opts).unwrap();
    assert_eq!(files.len(), FIGURES.len());
    for f in files {
        assert_eq!(png_size(&std::fs::read(f).unwrap()), (1024, 768));
    }
}

#[test]
fn thinning_keeps_the_ends_and_the_count() {
    let v: Vec<u32> = (0..10_000).collect();
    let t = thin(&v, 100);
    assert_eq!(t.len(), 100);
    assert_eq!((t[0], t[99]), (0, 9_999));
    assert_eq!(thin(&v[..5], 100).len(), 5);
}

#[test]
fn a_line_figure_is_a_png_with_its_lines_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lines.png");
    let series = [
        LineData {
            label: "a".into(),
            points: vec![(1.0, 0.01), (2.0, 0.02), (4.0, 0.5)],
        },
        LineData {
            label: "b".into(),
            points: vec![(1.0, 1e-4), (8.0, 0.0), (16.0, 1e-3)],
        },
    ];
    write_lines_png(&path, (640, 480), "t", "N", "y", &series).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (640, 480));
    // The first series' colour is on the figure.
    let c = SERIES[0];
    assert!(img.pixels().any(|p| p.0 == [c.0, c.1, c.2]));
}

#[test]
fn slugs_are_file_name_friendly() {
    assert_eq!(slug("periodic:0.1"), "periodic-0.1");
    assert_eq!(slug("lyapunov(V0=0.01)"), "lyapunov-V0-0.01");
    assert_eq!(slug("error:0.25"), "error-0.25");
}

#[test]
fn measured_velocities_match_the_held_command_on_a_straight_stretch() {
    let spec = stc_core::preset("paper-reach")
        .unwrap()
        .with_trigger("periodic:1")
        .unwrap()
        .compile()
        .unwrap();
    let data = traced_plot_data(&spec).unwrap();
    let m = data.measured_velocities();
    // Inside an interval the finite difference of exact arcs is the held command.
    let (i, s) = (500, &data.samples[500]);
    assert!(
        (m[i].1 - s.v_cmd).abs() < 1e-6 * (1.0 + s.v_cmd.abs()),
        "{:?} {:?}",
        m[i],
        s
    );
    assert!((m[i].2 - s.w_cmd).abs() < 1e-6 * (1.0 + s.w_cmd.abs()));
}
