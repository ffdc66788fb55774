//! SSD anchors as MediaPipe's SsdAnchorsCalculator makes them (fixed anchor size: only centres matter).

/// SsdAnchorsCalculator options (the subset the palm and pose detectors use).
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorOptions {
    pub input_size: usize,
    pub min_scale: f32,
    pub max_scale: f32,
    pub strides: &'static [usize],
    pub anchor_offset: f32,
    pub interpolated_scale_aspect_ratio: f32,
}

/// palm_detection_full / _lite: 192x192, 4 layers -> 2016 anchors.
pub const PALM: AnchorOptions = AnchorOptions {
    input_size: 192,
    min_scale: 0.148_437_5,
    max_scale: 0.75,
    strides: &[8, 16, 16, 16],
    anchor_offset: 0.5,
    interpolated_scale_aspect_ratio: 1.0,
};

/// pose_detection: 224x224, 5 layers -> 2254 anchors.
pub const POSE: AnchorOptions = AnchorOptions {
    input_size: 224,
    min_scale: 0.148_437_5,
    max_scale: 0.75,
    strides: &[8, 16, 32, 32, 32],
    anchor_offset: 0.5,
    interpolated_scale_aspect_ratio: 1.0,
};

/// An anchor centre (normalised to the detector input); width and height are 1 (fixed anchor size).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    pub x: f32,
    pub y: f32,
}

/// Generate the anchors in the order of the detector's output rows.
pub fn generate(opts: &AnchorOptions) -> Vec<Anchor> {
    let mut anchors = Vec::new();
    let n = opts.strides.len();
    let mut layer = 0;
    while layer < n {
        // Layers with the same stride share one feature map; each contributes an aspect ratio (1.0) plus
        // the interpolated one, so only the count of anchors per cell matters with fixed anchor sizes.
        let mut per_cell = 0;
        let mut last = layer;
        while last < n && opts.strides[last] == opts.strides[layer] {
            per_cell += 1;
            if opts.interpolated_scale_aspect_ratio > 0.0 {
                per_cell += 1;
            }
            last += 1;
        }
        let stride = opts.strides[layer];
        let fm = opts.input_size.div_ceil(stride);
        for y in 0..fm {
            for x in 0..fm {
                for _ in 0..per_cell {
                    anchors.push(Anchor {
                        x: (x as f32 + opts.anchor_offset) / fm as f32,
                        y: (y as f32 + opts.anchor_offset) / fm as f32,
                    });
                }
            }
        }
        layer = last;
    }
    anchors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchor_counts_match_the_models() {
        assert_eq!(generate(&PALM).len(), 2016);
        assert_eq!(generate(&POSE).len(), 2254);
    }

    #[test]
    fn first_and_last_anchor_centres() {
        let a = generate(&PALM);
        assert_eq!(
            a[0],
            Anchor {
                x: 0.5 / 24.0,
                y: 0.5 / 24.0
            }
        );
        assert_eq!(a[1], a[0]);
        assert_eq!(
            *a.last().unwrap(),
            Anchor {
                x: 11.5 / 12.0,
                y: 11.5 / 12.0
            }
        );
    }
}
