"""picc's prelude: the built-in vehicle interface, written in the .pi notation."""
