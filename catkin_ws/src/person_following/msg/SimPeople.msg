# follow_sim's truth for one rendered frame (/sim/people_info), in /sim/people's order.
Header header                 # stamp: the frame's render time (= the image's header.stamp)
float64 t_s                   # seconds since the scenario clock started
SimPerson[] people
