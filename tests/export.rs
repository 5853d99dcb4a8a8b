//! `piaf export`: a capture's buffers as one EXR with named channels, or one as PFM.

use crate::support::{piaf, stderr, temp_dir};

#[test]
fn export_writes_every_buffer_as_named_channels_and_one_as_pfm() {
    let dir = temp_dir();
    let capture = dir.path().join("c.capture");
    let data = piaf_format::random_capture(6, 4, 3, 8, 4, 9);
    data.write_atomic(&capture).unwrap();
    let opened = piaf_format::Capture::open(&capture).unwrap();
    let exr = dir.path().join("c.exr");
    let o = piaf(&[
        "export",
        capture.to_str().unwrap(),
        "--out",
        exr.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The beauty pass is the path-traced image itself, bit for bit.
    let (w, h, beauty) = piaf_metrics::read_exr(&exr).unwrap();
    assert_eq!((w, h), (6, 4));
    assert_eq!(beauty.as_slice(), opened.radiance());
    let text = stderr(&o);
    let layer = &opened.header().layers[0].name;
    for group in ["normal", "depth", "albedo", "emission", "samples"] {
        assert!(text.contains(group), "{group}: {text}");
    }
    assert!(
        text.contains("_radiance") && text.contains("_outliers"),
        "{text}"
    );
    assert!(!layer.is_empty());

    // One group as a PFM: header, then the rows from the bottom.
    let pfm = dir.path().join("n.pfm");
    let o = piaf(&[
        "export",
        capture.to_str().unwrap(),
        "--out",
        pfm.to_str().unwrap(),
        "--layer",
        "normal",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&pfm).unwrap();
    assert!(bytes.starts_with(b"PF\n6 4\n-1.0\n"));
    let last_row_first = f32::from_le_bytes(bytes[12..16].try_into().unwrap());
    assert_eq!(last_row_first, opened.normal()[3 * 6][0]);

    // A group the capture does not have is named, with the ones it has.
    let o = piaf(&[
        "export",
        capture.to_str().unwrap(),
        "--out",
        exr.to_str().unwrap(),
        "--layer",
        "nope",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("nope") && stderr(&o).contains("beauty"),
        "{}",
        stderr(&o)
    );
}
