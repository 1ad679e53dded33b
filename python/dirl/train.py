"""The main job. Until the learning stages land (issues 5-7), it runs the demo: the expert
drives a lap of the default track and prints lap time, average and top speed."""
from dirl.demo import main

if __name__ == "__main__":
    main()
