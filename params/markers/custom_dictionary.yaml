# A custom binary dictionary of coded targets like the AR course's (5 x 5 bits, 1-bit black border).
# Rows top first, 1 = white. Ids are the keys.
name: course_5x5
marker_size_bits: 5
border_bits: 1
max_correction_bits: 1
markers:
  608: ["10011", "00000", "11010", "01101", "10100"]
  609: ["01110", "10001", "00111", "11000", "01011"]
  610: ["11001", "01010", "10110", "00011", "11100"]
