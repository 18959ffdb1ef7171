//! One camera frame of MediaPipe Hands output: the detected hands and their
//! 21 landmarks (the schema of the README's landmark stream).

/// Landmarks per hand in MediaPipe Hands.
pub const LANDMARKS: usize = 21;

/// One detected hand.
#[derive(Debug, Clone, PartialEq)]
pub struct Hand {
    /// `true` for "Right" (MediaPipe's handedness label).
    pub right: bool,
    /// Detection confidence in [0, 1].
    pub score: f64,
    /// Image landmarks: x, y normalized to the image width and height, z
    /// MediaPipe's relative depth (wrist = 0, roughly the scale of x).
    pub landmarks: [[f64; 3]; LANDMARKS],
    /// World landmarks [m], hand-centred, when present.
    pub world_landmarks: Option<[[f64; 3]; LANDMARKS]>,
}

/// One camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time stamp [s].
    pub t: f64,
    /// Image width [px].
    pub width: u32,
    /// Image height [px].
    pub height: u32,
    /// Detected hands (possibly none).
    pub hands: Vec<Hand>,
    /// Robot configuration at the frame's time (for a tip-mounted camera), if logged.
    pub q: Option<Vec<f64>>,
}
