# Free space: the arm alone, nothing to touch (the circle and push scenarios).
kind: free
parameters: {}
