//! What can go wrong between raw detections and a pick plan.

use thiserror::Error;

/// A problem with detections, a configuration, a predictions record or a plan request.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SceneError {
    /// A raw detection has the wrong shape or a bad number.
    #[error("{kind} detection {index}: {message}")]
    InvalidDetection {
        /// `"object"` or `"grasp"`.
        kind: &'static str,
        /// Index in the input list.
        index: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A post-processing threshold is out of range.
    #[error("post-processing config: {0}")]
    InvalidConfig(String),
    /// A predictions record cannot become a scene.
    #[error("record \"{image}\": {message}")]
    InvalidRecord {
        /// The record's image id.
        image: String,
        /// What is wrong with it.
        message: String,
    },
    /// A relation refers to an object that does not exist, or to itself.
    #[error("relation {parent} -> {child}: {message}")]
    InvalidRelation {
        /// Index of the object underneath.
        parent: usize,
        /// Index of the object on top.
        child: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A pick target given by index scores too low for the confident view.
    #[error("object {index} ({class}) scores {score:.3}, not above --min-score {min_score}")]
    TargetNotConfident {
        /// The requested index.
        index: usize,
        /// Its class.
        class: String,
        /// Its score.
        score: f32,
        /// The view's minimum score.
        min_score: f32,
    },
    /// A pick target given by class is not a class that can be detected.
    #[error("unknown target class \"{class}\"; {known}")]
    UnknownTargetClass {
        /// The requested class.
        class: String,
        /// The classes that can be detected, in words.
        known: String,
    },
    /// A pick target given by index is not among the detected objects.
    #[error("target object {index} does not exist (the scene has {objects} objects)")]
    TargetOutOfRange {
        /// The requested index.
        index: usize,
        /// How many objects the scene has.
        objects: usize,
    },
}
