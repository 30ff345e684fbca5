# The real close-range set: real photographs of people near the camera, in several poses,
# with objects held in front of the body (SOURCES.md: packages, files, sha256, licences).
# people: box_tlwh (px) of each person that at least 60 % shows; the crowd far behind in
# messi5 is not annotated. The boxes were checked by eye on an overlay (they follow
# SSDLite's, which fitted every person; IoU >= 0.3 counts a hit, so a few px do not matter).
# series: the same person at one distance in two poses (basketball1 -> basketball2).
# pose: what the frame shows, for the report.
# widened: per person, whether arms or a held object visibly widen the box beyond the body
# (by eye); the keypoint width must narrow those and leave the others alone.
images:
  - file: astronaut.jpg
    pose: upper body filling the frame, a helmet held in front of the body
    people: [[3, 32, 370, 477]]
    widened: [false]
  - file: cameraman.jpg
    pose: upper body at arm's length, hands on a camera in front of the face
    people: [[1, 67, 301, 445]]
    widened: [true]
  - file: basketball1.jpg
    pose: left, arms up holding a ball; right, turned away, close, cut by the frame
    people: [[30, 81, 130, 397], [438, 18, 200, 454]]
    series: [basketball_left, basketball_right]
    widened: [false, false]
  - file: basketball2.jpg
    pose: the same two men a moment later, ball lower, right one turning
    people: [[32, 83, 126, 394], [443, 20, 195, 454]]
    series: [basketball_left, basketball_right]
    widened: [false, false]
  - file: messi5.jpg
    pose: arms out wide, kicking
    people: [[82, 65, 364, 262]]
    widened: [true]
  - file: grace_hopper.jpg
    pose: head and shoulders filling the frame, cut by both sides, hands out of view
    people: [[1, 12, 507, 587]]
    widened: [false]
