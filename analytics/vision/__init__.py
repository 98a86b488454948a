"""The vision system (abort-and-retry paper, Sec. VI): count and locate held markers."""
